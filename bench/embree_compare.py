#!/usr/bin/env python3
"""ivray against Embree (embreex) on the same triangles and the same primary rays.

For each case the Rust side (crates/ivray/examples/trace_dump.rs) dumps world-space triangles
and rays and measures ivray's build time and closest-hit throughput; this script then builds an
Embree scene on the same triangles and traces the same rays with embreex's single-ray
`EmbreeScene.run(origins, dirs, output=1)` (rtcIntersect1 per ray; it releases the GIL, so
the all-core figure splits the rays over a thread pool), and prints a Markdown table.

Cases:
  * Inventor samples (default: the five with the most triangles), prepared as `ivray render`
    does (viewer camera, view all), rays through the pixel centres of a W×H image. Analytic
    shapes (spheres, cubes, cones, cylinders) are not triangles: both sides get only the mesh
    instances' triangles, flattened into world space (ivray traces them as one mesh with an
    identity transform and no culling, as Embree does). ivray's figure on the scene as it
    renders it (two-level BVH, analytic shapes, culling) is reported separately.
  * mesh1m: the render crate's generated ~1M-triangle displaced sphere and its 1024² rays,
    dumped by `cargo bench -p render --bench trace -- --dump DIR` and read back by
    `trace_dump --raw DIR`.

Measured (medians; each round runs ivray's process, then Embree, so the peer is always
measured in the same run, interleaved):
  * build: ivray `Scene::build` of the one-mesh scene; Embree `rtcCommitScene` (the first
    `run` of one ray). embreex's `TriangleMesh` copy into Embree's buffers is Python-level
    indexing, so it is reported apart and not counted. Both with all cores and pinned to one
    core (`taskset -c 0`, a separate process each).
  * trace: wall time of all rays on one thread (and its thread CPU time), and on all cores.
  * overhead floor: embreex on rays that start outside the scene's bounding sphere and point
    away from it (the wrapper's per-ray cost plus a root-box miss).
  * memory: ivray's accel bytes per triangle (nodes and leaf triangles) and the resident-set
    growth of one build (peak and kept, /proc/self/clear_refs + VmHWM) for both; Embree's
    figure includes its own copy of the vertex (16 B) and index (12 B) buffers, which ivray
    keeps in the scene description (not counted), so it is also shown without them.
  * agreement: hit masks, prim ids and t of ivray against Embree.

Usage:
  python3 bench/embree_compare.py                       # default samples + mesh1m, 1024x1024
  python3 bench/embree_compare.py --scene household/teapot.iv --size 512x512 --rounds 1
  python3 bench/embree_compare.py --no-mesh1m --json /tmp/embree.json
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MODELS = Path("/usr/share/inventor/data/models")
DEFAULT_SCENES = [
    "household/teapot.iv",
    "scenes/chesschairs.iv",
    "geography/earth.iv",
    "vehicles/kittyHawk.iv",
    "robots/robotcop.iv",
]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
TRACE_DUMP = TARGET / "release" / "examples" / "trace_dump"


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


def parse_kv(text):
    out = {}
    for line in text.splitlines():
        k, _, v = line.partition(" ")
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v
    return out


def run_ivray(argv, pin=False):
    cmd = (["taskset", "-c", "0"] if pin else []) + [str(TRACE_DUMP)] + argv
    log("  $", " ".join(cmd))
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"trace_dump failed ({p.returncode}):\n{p.stderr}")
    return parse_kv(p.stdout)


def status_bytes(field):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field):
                return int(line.split()[1]) * 1024
    return None


def reset_peak():
    """Returns freed heap to the system (so that a later trim cannot make a build look
    smaller), then resets VmHWM to the current resident set."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def load_dump(d):
    d = Path(d)
    v = np.fromfile(d / "vertices.f32", dtype="<f4").reshape(-1, 3)
    i = np.fromfile(d / "indices.u32", dtype="<u4").reshape(-1, 3)
    r = np.fromfile(d / "rays.f32", dtype="<f4").reshape(-1, 6)
    t = np.fromfile(d / "hit_t.f32", dtype="<f4")
    p = np.fromfile(d / "hit_prim.u32", dtype="<u4")
    return v, i.astype(np.int32), np.ascontiguousarray(r[:, :3]), np.ascontiguousarray(r[:, 3:]), t, p


def embree_build(device, v, i, origin1, dir1):
    """A fresh Embree scene on (v, i): (scene, mesh copy s, commit s)."""
    from embreex import mesh_construction, rtcore_scene

    t0 = time.perf_counter()
    scene = rtcore_scene.EmbreeScene(device)
    mesh = mesh_construction.TriangleMesh(scene, v, i)
    t1 = time.perf_counter()
    scene.run(origin1, dir1)  # commits the scene (rtcCommitScene), then traces one ray
    t2 = time.perf_counter()
    del mesh  # the scene holds the geometry (rtcAttachGeometry), not the Python object
    return scene, t1 - t0, t2 - t1


def embree_build_child(dump, reps):
    """Build-time child: pinned to one CPU before Embree (TBB) starts, so it builds on one."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from embreex import rtcore

    v, i, o, d, _, _ = load_dump(dump)
    dev = rtcore.EmbreeDevice()
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    embree_build(dev, tri, np.array([[0, 1, 2]], dtype=np.int32), o[:1], d[:1])  # warm up
    commits, copies = [], []
    for _ in range(reps):
        s, c, b = embree_build(dev, v, i, o[:1], d[:1])
        copies.append(c)
        commits.append(b)
        del s
    print(json.dumps({"commit_s": med(commits), "copy_s": med(copies)}))


def embree_memory_child(dump):
    """Memory child: a fresh process that loads only the triangles (no rays), so that no
    freed memory of earlier work is reused or trimmed while the build is measured."""
    from embreex import rtcore

    v = np.fromfile(Path(dump) / "vertices.f32", dtype="<f4").reshape(-1, 3)
    i = np.fromfile(Path(dump) / "indices.u32", dtype="<u4").reshape(-1, 3).astype(np.int32)
    o1 = np.zeros((1, 3), dtype=np.float32)
    d1 = np.array([[0, 0, 1]], dtype=np.float32)
    dev = rtcore.EmbreeDevice()
    # Warm up the device and TBB's pool on one triangle, outside the figure.
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    embree_build(dev, tri, np.array([[0, 1, 2]], dtype=np.int32), o1, d1)
    have = reset_peak()
    rss0, anon0 = status_bytes("VmRSS:"), status_bytes("RssAnon:")
    scene, _, _ = embree_build(dev, v, i, o1, d1)
    hwm, anon1 = status_bytes("VmHWM:"), status_bytes("RssAnon:")
    print(json.dumps({"peak": hwm - rss0 if have else None, "kept": anon1 - anon0,
                      "buffers": 16 * len(v) + 12 * len(i)}))
    del scene


def embree_child(flag, dump, reps=None, pin=False):
    cmd = (["taskset", "-c", "0"] if pin else []) + [sys.executable, __file__, flag, str(dump)]
    if reps is not None:
        cmd += ["--build-reps", str(reps)]
    log("  $", " ".join(cmd))
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"Embree child failed:\n{p.stderr}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def embree_pinned_build(dump, reps):
    return embree_child("--embree-build-child", dump, reps, pin=True)


class Embree:
    """Embree on one dump: one scene for the traces, fresh scenes for the timed builds."""

    def __init__(self, dump):
        from embreex import rtcore

        self.v, self.i, self.o, self.d, self.iv_t, self.iv_p = load_dump(dump)
        self.device = rtcore.EmbreeDevice()
        o1, d1 = self.o[:1], self.d[:1]
        self.scene, _, _ = embree_build(self.device, self.v, self.i, o1, d1)
        self.threads = len(os.sched_getaffinity(0))
        self.pool = ThreadPoolExecutor(self.threads)
        lo, hi = self.v.min(axis=0), self.v.max(axis=0)
        centre, diag = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
        # Floor rays: from outside the bounding sphere, pointing away from it.
        away = self.o - centre
        n = np.linalg.norm(away, axis=1, keepdims=True)
        away = np.where(n > 0, away / np.maximum(n, 1e-30), np.array([0, 0, 1], dtype=np.float32))
        self.floor_o = np.ascontiguousarray((centre + away * (n + 2 * diag)).astype(np.float32))
        self.floor_d = np.ascontiguousarray(away.astype(np.float32))

    def build(self, reps):
        commits, copies = [], []
        for _ in range(reps):
            s, c, b = embree_build(self.device, self.v, self.i, self.o[:1], self.d[:1])
            copies.append(c)
            commits.append(b)
            del s
        return med(commits), med(copies)

    def trace1(self, reps):
        walls, cpus = [], []
        for _ in range(reps):
            c0, t0 = time.thread_time(), time.perf_counter()
            out = self.scene.run(self.o, self.d, output=1)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.thread_time() - c0)
        self.out = out
        return med(walls), med(cpus)

    def trace_n(self, reps, chunk=8192):
        starts = range(0, len(self.o), chunk)
        walls = []
        for _ in range(reps):
            t0 = time.perf_counter()
            list(self.pool.map(lambda a: self.scene.run(self.o[a:a + chunk], self.d[a:a + chunk], output=1), starts))
            walls.append(time.perf_counter() - t0)
        return med(walls)

    def floor(self, reps):
        walls = []
        for _ in range(reps):
            t0 = time.perf_counter()
            self.scene.run(self.floor_o, self.floor_d, output=1)
            walls.append(time.perf_counter() - t0)
        return med(walls)

    def agreement(self):
        out = self.out
        em_hit = out["primID"] != -1
        iv_hit = np.isfinite(self.iv_t)
        both = em_hit & iv_hit
        rel = np.abs(self.iv_t[both] - out["tfar"][both]) / np.maximum(out["tfar"][both], 1e-30)
        return {
            "embree_hits": int(em_hit.sum()),
            "ivray_hits": int(iv_hit.sum()),
            "mask_disagree": int((em_hit != iv_hit).sum()),
            "prim_disagree": int((self.iv_p[both].astype(np.int64) != out["primID"][both]).sum()),
            "t_rel_max": float(rel.max()) if rel.size else 0.0,
            "embree_sum_t": float(out["tfar"][em_hit].astype(np.float64).sum()),
        }


DIRECT = None  # path of the compiled embree_direct.c, or None


def build_direct(work):
    """Compiles bench/embree_direct.c against the libembree4 that embreex ships."""
    global DIRECT
    import embreex

    libs = Path(embreex.__file__).resolve().parent.parent / "embreex.libs"
    lib = sorted(libs.glob("libembree4*.so*"))
    if not lib:
        log(f"   no libembree4 in {libs}: the C loop is skipped")
        return
    out = Path(work) / "embree_direct"
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = ["gcc", "-O2", "-o", str(out), str(ROOT / "bench" / "embree_direct.c"), f"-L{libs}",
           f"-l:{lib[0].name}", f"-Wl,-rpath,{libs}", "-lpthread", "-lm"]
    log("  $", " ".join(cmd))
    try:
        subprocess.run(cmd, check=True)
        DIRECT = out
    except (OSError, subprocess.CalledProcessError) as e:
        log(f"   cannot compile the C loop ({e}): it is skipped")


def run_direct(dump, reps, pin=False):
    cmd = (["taskset", "-c", "0"] if pin else []) + [str(DIRECT), str(dump), str(reps)]
    log("  $", " ".join(cmd))
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"embree_direct failed ({p.returncode}):\n{p.stderr}")
    return parse_kv(p.stdout)


def measure(name, first_argv, raw_dir, args):
    """One case: `rounds` × (ivray process, embreex in this process, Embree C process), then the
    builds pinned to one core."""
    log(f"== {name}")
    ivs = [run_ivray(first_argv + ["--reps", str(args.reps)])]
    em = Embree(raw_dir)
    rounds, cs = [], []
    for k in range(args.rounds):
        if k > 0:
            ivs.append(run_ivray(first_argv_no_dump(first_argv) + ["--reps", str(args.reps)]))
        eb, ec = em.build(args.build_reps)
        t1, c1 = em.trace1(args.reps)
        tn = em.trace_n(args.reps)
        rounds.append({"build": eb, "copy": ec, "t1": t1, "c1": c1, "tn": tn})
        if DIRECT:
            cs.append(run_direct(raw_dir, args.reps))
    floor = em.floor(args.reps)
    agree = em.agreement()
    iv1 = run_ivray(["--raw", str(raw_dir), "--reps", str(args.build_reps)], pin=True)
    if DIRECT:
        c1core = run_direct(raw_dir, args.build_reps, pin=True)
        em_build, em_build1 = med([c["build_ms"] for c in cs]), c1core["build_ms"]
        mem = {"peak": cs[0].get("build_peak_rss_bytes"), "kept": cs[0]["build_kept_rss_bytes"],
               "buffers": cs[0]["buffer_bytes"]}
    else:
        em_build = med([x["build"] for x in rounds]) * 1e3
        em_build1 = embree_pinned_build(raw_dir, args.build_reps)["commit_s"] * 1e3
        mem = embree_child("--embree-memory-child", raw_dir)
    rays = len(em.o)
    tris = len(em.i)
    mr = lambda s: rays / s / 1e6
    iv = lambda k: med([r.get(k) for r in ivs])
    cm = lambda k: med([c.get(k) for c in cs]) if cs else float("nan")
    r = {
        "case": name,
        "size": args.size,
        "triangles": tris,
        "vertices": len(em.v),
        "rays": rays,
        "hit_fraction": agree["embree_hits"] / rays,
        "ivray_build_ms": iv("build_ms"),
        "ivray_build_ms_1core": iv1.get("build_ms"),
        "embree_build_ms": em_build,
        "embree_build_ms_1core": em_build1,
        "embreex_commit_ms": med([x["build"] for x in rounds]) * 1e3,
        "embree_mesh_copy_ms": med([x["copy"] for x in rounds]) * 1e3,
        "ivray_1t_mrays": iv("trace1_mrays"),
        "ivray_1t_cpu_mrays": iv("trace1_cpu_mrays"),
        "ivray_nt_mrays": iv("traceN_mrays"),
        "embreec_1t_mrays": mr(cm("trace1_s")),
        "embreec_1t_cpu_mrays": mr(cm("trace1_cpu_s")),
        "embreec_nt_mrays": mr(cm("traceN_s")),
        "embreec_mask_disagree": cm("mask_disagree"),
        "embreex_1t_mrays": mr(med([x["t1"] for x in rounds])),
        "embreex_1t_cpu_mrays": mr(med([x["c1"] for x in rounds])),
        "embreex_nt_mrays": mr(med([x["tn"] for x in rounds])),
        "threads": em.threads,
        "embreex_floor_ns_per_ray": floor / rays * 1e9,
        "ivray_accel_bytes_per_tri": iv("accel_bytes_per_triangle"),
        "ivray_build_peak_bytes_per_tri": iv("build_peak_rss_bytes") / tris,
        "ivray_build_kept_bytes_per_tri": iv("build_kept_rss_bytes") / tris,
        "embree_build_peak_bytes_per_tri": mem["peak"] / tris if mem["peak"] is not None else float("nan"),
        "embree_build_kept_bytes_per_tri": mem["kept"] / tris,
        "embree_buffers_bytes_per_tri": mem["buffers"] / tris,
        "ivray_hits": iv("hits"),
        "ivray_sum_t": iv("sum_t"),
        **agree,
        "scene_ivray_1t_mrays": iv("scene_trace1_mrays"),
        "scene_ivray_1t_cpu_mrays": iv("scene_trace1_cpu_mrays"),
        "scene_ivray_nt_mrays": iv("scene_traceN_mrays"),
        "scene_ivray_build_ms": iv("scene_build_ms"),
        "scene_triangles_placed": iv("scene_triangles_placed"),
        "scene_analytic_left_out": iv("analytic_instances_left_out"),
        "ivray_rounds": ivs,
        "embreex_rounds": rounds,
        "embreec_rounds": cs,
    }
    for peer in ("embreec", "embreex"):
        r[f"ratio_1t_{peer}"] = r["ivray_1t_mrays"] / r[f"{peer}_1t_mrays"]
        r[f"ratio_1t_cpu_{peer}"] = r["ivray_1t_cpu_mrays"] / r[f"{peer}_1t_cpu_mrays"]
        r[f"ratio_nt_{peer}"] = r["ivray_nt_mrays"] / r[f"{peer}_nt_mrays"]
    log(f"   1 thread Mrays/s: ivray {r['ivray_1t_mrays']:.2f}, Embree C {r['embreec_1t_mrays']:.2f}, "
        f"embreex {r['embreex_1t_mrays']:.2f}; build ms ivray {r['ivray_build_ms']:.1f}, "
        f"Embree {r['embree_build_ms']:.1f}")
    return r


def first_argv_no_dump(argv):
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--dump":
            skip = True
        else:
            out.append(a)
    return out


def table(results):
    n = results[0]["threads"] if results else 2
    lines = [
        "| case | triangles | rays (hit %) | 1 thread Mrays/s: ivray / Embree C / embreex | ivray ÷ Embree C "
        "| per CPU s: ivray / Embree C (ratio) | ivray ÷ embreex "
        f"| {n} threads Mrays/s: ivray / Embree C / embreex | hit masks (ivray vs embreex; vs C) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        mask = "agree" if r["mask_disagree"] == 0 else f"{r['mask_disagree']} differ"
        if r["prim_disagree"]:
            mask += f", {r['prim_disagree']} prim ids differ"
        mask += f", t rel. diff ≤ {r['t_rel_max']:.0e}; "
        c = r["embreec_mask_disagree"]
        mask += "–" if c != c else ("agree" if c == 0 else f"{int(c)} differ")
        lines.append(
            f"| {r['case']} | {r['triangles']} | {r['rays']} ({100 * r['hit_fraction']:.0f} %) "
            f"| {r['ivray_1t_mrays']:.2f} / {r['embreec_1t_mrays']:.2f} / {r['embreex_1t_mrays']:.2f} "
            f"| **{r['ratio_1t_embreec']:.2f}×** "
            f"| {r['ivray_1t_cpu_mrays']:.2f} / {r['embreec_1t_cpu_mrays']:.2f} ({r['ratio_1t_cpu_embreec']:.2f}×) "
            f"| {r['ratio_1t_embreex']:.2f}× "
            f"| {r['ivray_nt_mrays']:.2f} / {r['embreec_nt_mrays']:.2f} / {r['embreex_nt_mrays']:.2f} "
            f"| {mask} |"
        )
    lines += [
        "",
        "| case | build ms, all cores: ivray / Embree | build ms, 1 core: ivray / Embree | ivray accel B/tri "
        "| build RSS peak / kept B/tri: ivray | … Embree | Embree kept − its vertex+index copy B/tri "
        "| embreex: mesh copy ms, floor ns/ray | ivray as rendered: placed triangles; 1 thread (per CPU s) / "
        "all Mrays/s; build ms |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        scene = "–"
        if r["scene_ivray_1t_mrays"] == r["scene_ivray_1t_mrays"]:  # not NaN
            left = int(r["scene_analytic_left_out"])
            scene = (f"{int(r['scene_triangles_placed'])}{f' + {left} analytic' if left else ''}; "
                     f"{r['scene_ivray_1t_mrays']:.2f} ({r['scene_ivray_1t_cpu_mrays']:.2f}) / "
                     f"{r['scene_ivray_nt_mrays']:.2f}; {r['scene_ivray_build_ms']:.1f}")
        lines.append(
            f"| {r['case']} | {r['ivray_build_ms']:.1f} / {r['embree_build_ms']:.1f} "
            f"| {r['ivray_build_ms_1core']:.1f} / {r['embree_build_ms_1core']:.1f} "
            f"| {r['ivray_accel_bytes_per_tri']:.1f} "
            f"| {r['ivray_build_peak_bytes_per_tri']:.0f} / {r['ivray_build_kept_bytes_per_tri']:.0f} "
            f"| {r['embree_build_peak_bytes_per_tri']:.0f} / {r['embree_build_kept_bytes_per_tri']:.0f} "
            f"| {r['embree_build_kept_bytes_per_tri'] - r['embree_buffers_bytes_per_tri']:.0f} "
            f"| {r['embree_mesh_copy_ms']:.1f}, {r['embreex_floor_ns_per_ray']:.0f} | {scene} |"
        )
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", action="append", help="sample (relative to the models folder) or path; repeatable")
    ap.add_argument("--size", default="1024x1024", help="image size of the primary rays (WxH)")
    ap.add_argument("--no-mesh1m", action="store_true", help="skip the generated 1M-triangle mesh")
    ap.add_argument("--mesh1m-dir", default="/tmp/ivray-bench/mesh1m",
                    help="dump folder of the render crate's trace bench (made if missing)")
    ap.add_argument("--work", default="/tmp/ivray-bench", help="dump folders of the samples")
    ap.add_argument("--rounds", type=int, default=3, help="ivray process + Embree rounds (interleaved)")
    ap.add_argument("--reps", type=int, default=5, help="traces per round and side")
    ap.add_argument("--build-reps", type=int, default=5, help="builds per round and side")
    ap.add_argument("--no-build", action="store_true", help="do not run cargo build first")
    ap.add_argument("--no-c", action="store_true", help="skip the C loop (bench/embree_direct.c)")
    ap.add_argument("--json", help="also write every figure to this JSON file")
    ap.add_argument("--embree-build-child", help=argparse.SUPPRESS)
    ap.add_argument("--embree-memory-child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.embree_build_child:
        embree_build_child(args.embree_build_child, args.build_reps)
        return
    if args.embree_memory_child:
        embree_memory_child(args.embree_memory_child)
        return
    try:
        import embreex  # noqa: F401
    except ImportError:
        sys.exit("embreex is not installed: pip install embreex")

    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "ivray", "--example", "trace_dump"], cwd=ROOT, check=True,
                       stdout=sys.stderr)
    if not TRACE_DUMP.exists():
        sys.exit(f"{TRACE_DUMP} missing: cargo build --release -p ivray --example trace_dump")

    load0 = f"{os.getloadavg()[0]:.2f}"
    if not args.no_c:
        build_direct(args.work)
    scenes = args.scene or DEFAULT_SCENES
    results = []
    for s in scenes:
        path = Path(s) if Path(s).is_file() else MODELS / s
        if not path.is_file():
            sys.exit(f"{path}: no such scene (is inventor-data installed?)")
        name = s if not Path(s).is_absolute() else path.name
        dump = Path(args.work) / name.replace("/", "_").removesuffix(".iv")
        argv = [str(path), "--size", args.size, "--allow-outside-includes", "--dump", str(dump)]
        results.append(measure(name, argv, dump, args))

    if not args.no_mesh1m:
        d = Path(args.mesh1m_dir)
        if not (d / "rays.f32").exists():
            log(f"== dumping the 1M-triangle mesh to {d}")
            p = subprocess.run(["cargo", "bench", "-p", "render", "--bench", "trace", "--", "--dump", str(d)],
                               cwd=ROOT, stdout=sys.stderr)
            if p.returncode != 0:
                log("   the trace bench failed: mesh1m skipped (give a dump with --mesh1m-dir)")
        if (d / "rays.f32").exists():
            results.append(measure("mesh1m (trace bench)", ["--raw", str(d), "--dump", str(d)], d, args))

    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    if not commit:  # an exported snapshot (git archive) names its commit in SNAP_COMMIT
        snap = ROOT / "SNAP_COMMIT"
        commit = snap.read_text().strip() if snap.exists() else "?"
    print(f"Embree 4 single-ray rtcIntersect1 (C loop: bench/embree_direct.c; and embreex), {os.cpu_count()} CPUs, image {args.size}, "
          f"{args.rounds} rounds × {args.reps} reps, medians; ivray at {commit}; load average "
          f"{load0} at start, {os.getloadavg()[0]:.2f} at end\n")
    print(table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
