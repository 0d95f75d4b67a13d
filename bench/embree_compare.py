#!/usr/bin/env python3
"""ivray against Embree (embreex) on the same triangles and the same rays.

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
  * three kinds of rays, all dumped by trace_dump so both sides trace the same ones: camera
    rays; shadow rays from each camera ray's hit toward a point light half a diagonal above
    the scene's box (dir = light − origin, t in (1e-4, 1)); incoherent rays (seeded random
    origins in the bounding sphere, uniform directions). ivray's side goes through the render
    crate's public calls: `Scene::intersect` (single), `Scene::intersect_many` (the batch
    call, "packet" in the tables: one 256-ray tile a call; since 2026-12-23 it walks each ray
    alone, which beat ivray's 8-ray packets) and `Scene::occluded_many` (occluded, also one
    walk a ray); the C loop's through rtcIntersect1/8/16, rtcOccluded1/8/16 (8 or 16
    consecutive rays a packet).
  * scaling (`--scaling`): the trace bench's displaced sphere at ≈10k to 1M triangles (same
    camera), ns a ray on one thread and the 1 → all-threads speed-up, both sides.

`--json OUT` writes one object per case with at least `case`, `ivray_single`, `ivray_packet`,
`ivray_occluded`, `ivray_random`, `embree_single`, `embree_packet8`, `embree_packet16`,
`embree_occluded`, `embree_random` (Mrays/s, one thread) and `build_ivray_ms`,
`build_embree_ms` (all cores); `--ivray-only` measures ivray alone (no Embree needed; the
embree_* fields are null), which is what the smoke test bench/embree_compare_smoke.sh runs.

Usage:
  python3 bench/embree_compare.py                       # default samples + mesh1m, 1024x1024
  python3 bench/embree_compare.py --scene household/teapot.iv --size 512x512 --rounds 1
  python3 bench/embree_compare.py --no-mesh1m --json /tmp/embree.json
  python3 bench/embree_compare.py --rounds 1 --no-mesh1m --size 256x256    # quick
  python3 bench/embree_compare.py --scaling --no-mesh1m --scene household/teapot.iv
  python3 bench/embree_compare.py --ivray-only --rounds 1 --no-mesh1m --size 64x64 --json o.json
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

try:
    import numpy as np
except ImportError:  # only the Embree side needs numpy; --ivray-only runs without it
    np = None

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
# The trace bench's displaced sphere: rings for ≈10k, 30k, 100k, 300k and 1M triangles
# (≈ 4·rings²; 500 rings is mesh1m's 998 000).
SCALING_RINGS = [50, 87, 158, 274, 500]
# Fields every case of --json has (Mrays/s on one thread; build ms on all cores).
REQUIRED = ["case", "ivray_single", "ivray_packet", "ivray_occluded", "ivray_random", "embree_single",
            "embree_packet8", "embree_packet16", "embree_occluded", "embree_random", "build_ivray_ms",
            "build_embree_ms"]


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


def nan_to_none(x):
    return None if isinstance(x, float) and x != x else x


def measure(name, first_argv, raw_dir, args):
    """One case: `rounds` × (ivray process, embreex in this process, Embree C process), then the
    builds pinned to one core. With --ivray-only, ivray's processes alone."""
    log(f"== {name}")
    ivs = [run_ivray(first_argv + ["--reps", str(args.reps)])]
    em = None if args.ivray_only else Embree(raw_dir)
    rounds, cs = [], []
    for k in range(args.rounds):
        if k > 0:
            ivs.append(run_ivray(first_argv_no_dump(first_argv) + ["--reps", str(args.reps)]))
        if em is not None:
            eb, ec = em.build(args.build_reps)
            t1, c1 = em.trace1(args.reps)
            tn = em.trace_n(args.reps)
            rounds.append({"build": eb, "copy": ec, "t1": t1, "c1": c1, "tn": tn})
        if DIRECT:
            cs.append(run_direct(raw_dir, args.reps))
    iv1 = run_ivray(["--raw", str(raw_dir), "--reps", str(args.build_reps), "--build-only"], pin=True)
    nan = float("nan")
    if em is not None:
        floor = em.floor(args.reps)
        agree = em.agreement()
    else:
        floor = nan
        agree = {"embree_hits": None, "ivray_hits": None, "mask_disagree": None, "prim_disagree": None,
                 "t_rel_max": None, "embree_sum_t": None}
    if DIRECT:
        c1core = run_direct(raw_dir, args.build_reps, pin=True)
        em_build, em_build1 = med([c["build_ms"] for c in cs]), c1core["build_ms"]
        mem = {"peak": cs[0].get("build_peak_rss_bytes"), "kept": cs[0]["build_kept_rss_bytes"],
               "buffers": cs[0]["buffer_bytes"]}
    elif em is not None:
        em_build = med([x["build"] for x in rounds]) * 1e3
        em_build1 = embree_pinned_build(raw_dir, args.build_reps)["commit_s"] * 1e3
        mem = embree_child("--embree-memory-child", raw_dir)
    else:
        em_build = em_build1 = nan
        mem = {"peak": None, "kept": nan, "buffers": nan}
    iv = lambda k: med([r.get(k) for r in ivs])
    cm = lambda k: med([c.get(k) for c in cs]) if cs else nan
    rays = int(iv("rays"))
    tris = int(iv("triangles"))
    n_shadow = iv("shadow_rays")
    n_random = iv("random_rays")
    # Mrays/s from a C-loop time key, for `count` rays.
    cmr = lambda k, count: count / cm(k) / 1e6 if cs else nan
    hit_fraction = iv("hits") / rays
    r = {
        "case": name,
        "size": args.size,
        "triangles": tris,
        "vertices": int(iv("vertices")),
        "rays": rays,
        "shadow_rays": n_shadow,
        "random_rays": n_random,
        "hit_fraction": hit_fraction,
        # The fields the issue names (one thread, Mrays/s; builds on all cores).
        "ivray_single": iv("trace1_mrays"),
        "ivray_packet": iv("packet_trace1_mrays"),
        "ivray_occluded": iv("shadow_trace1_mrays"),
        "ivray_random": iv("random_trace1_mrays"),
        "embree_single": cmr("trace1_s", rays),
        "embree_packet8": cmr("packet8_trace1_s", rays),
        "embree_packet16": cmr("packet16_trace1_s", rays),
        "embree_occluded": cmr("shadow1_trace1_s", n_shadow),
        "embree_random": cmr("random_trace1_s", n_random),
        "build_ivray_ms": iv("build_ms"),
        "build_embree_ms": em_build,
        # More of the same: per CPU second, all threads, the other calls.
        "ivray_single_cpu": iv("trace1_cpu_mrays"),
        "ivray_packet_cpu": iv("packet_trace1_cpu_mrays"),
        "ivray_occluded_cpu": iv("shadow_trace1_cpu_mrays"),
        "ivray_random_cpu": iv("random_trace1_cpu_mrays"),
        "ivray_occluded1": iv("shadow1_trace1_mrays"),
        "ivray_random_packet": iv("random_packet_trace1_mrays"),
        "embree_single_cpu": cmr("trace1_cpu_s", rays),
        "embree_packet8_cpu": cmr("packet8_trace1_cpu_s", rays),
        "embree_packet16_cpu": cmr("packet16_trace1_cpu_s", rays),
        "embree_occluded_cpu": cmr("shadow1_trace1_cpu_s", n_shadow),
        "embree_random_cpu": cmr("random_trace1_cpu_s", n_random),
        "embree_occluded8": cmr("shadow8_trace1_s", n_shadow),
        "embree_occluded16": cmr("shadow16_trace1_s", n_shadow),
        "ivray_single_nt": iv("traceN_mrays"),
        "ivray_packet_nt": iv("packet_traceN_mrays"),
        "ivray_occluded_nt": iv("shadow_traceN_mrays"),
        "ivray_random_nt": iv("random_traceN_mrays"),
        "embree_single_nt": cmr("traceN_s", rays),
        "embree_packet8_nt": cmr("packet8_traceN_s", rays),
        "embree_packet16_nt": cmr("packet16_traceN_s", rays),
        "embree_occluded_nt": cmr("shadow1_traceN_s", n_shadow),
        "embree_occluded16_nt": cmr("shadow16_traceN_s", n_shadow),
        "embree_random_nt": cmr("random_traceN_s", n_random),
        "build_ivray_ms_1core": iv1.get("build_ms"),
        "build_ivray_cpu_ms": iv("build_cpu_ms"),
        "build_embree_ms_1core": em_build1,
        "ivray_shadow_blocked": iv("shadow_blocked"),
        "embree_shadow_disagree": cm("shadow_disagree"),
        "embree_shadow16_disagree": cm("shadow16_disagree"),
        "ivray_random_hits": iv("random_hits"),
        "embree_random_mask_disagree": cm("random_mask_disagree"),
        "embree_packet8_mask_disagree": cm("packet8_mask_disagree"),
        # The names of earlier versions of this script, kept for old readers.
        "ivray_build_ms": iv("build_ms"),
        "ivray_build_ms_1core": iv1.get("build_ms"),
        "embree_build_ms": em_build,
        "embree_build_ms_1core": em_build1,
        "embreex_commit_ms": med([x["build"] for x in rounds]) * 1e3,
        "embree_mesh_copy_ms": med([x["copy"] for x in rounds]) * 1e3,
        "ivray_1t_mrays": iv("trace1_mrays"),
        "ivray_1t_cpu_mrays": iv("trace1_cpu_mrays"),
        "ivray_nt_mrays": iv("traceN_mrays"),
        "embreec_1t_mrays": cmr("trace1_s", rays),
        "embreec_1t_cpu_mrays": cmr("trace1_cpu_s", rays),
        "embreec_nt_mrays": cmr("traceN_s", rays),
        "embreec_mask_disagree": cm("mask_disagree"),
        "embreex_1t_mrays": rays / med([x["t1"] for x in rounds]) / 1e6 if rounds else nan,
        "embreex_1t_cpu_mrays": rays / med([x["c1"] for x in rounds]) / 1e6 if rounds else nan,
        "embreex_nt_mrays": rays / med([x["tn"] for x in rounds]) / 1e6 if rounds else nan,
        "threads": int(iv("threads")),
        "embreex_floor_ns_per_ray": floor / rays * 1e9,
        "ivray_accel_bytes_per_tri": iv("accel_bytes_per_triangle"),
        "ivray_build_peak_bytes_per_tri": iv("build_peak_rss_bytes") / tris,
        "ivray_build_kept_bytes_per_tri": iv("build_kept_rss_bytes") / tris,
        "embree_build_peak_bytes_per_tri": mem["peak"] / tris if mem["peak"] is not None else nan,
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
    log(f"   1 thread Mrays/s: ivray single {r['ivray_single']:.2f}, packet {r['ivray_packet']:.2f}, "
        f"occluded {r['ivray_occluded']:.2f}, random {r['ivray_random']:.2f}; Embree C single "
        f"{r['embree_single']:.2f}, 8 {r['embree_packet8']:.2f}, 16 {r['embree_packet16']:.2f}, occluded "
        f"{r['embree_occluded']:.2f}, random {r['embree_random']:.2f}; build ms ivray {r['build_ivray_ms']:.1f}, "
        f"Embree {r['build_embree_ms']:.1f}")
    return {k: nan_to_none(v) for k, v in r.items()}


def measure_scaling(rings, args):
    """One size of the displaced sphere: one ivray process and one C process (no embreex, no
    pinned builds), `reps` passes each."""
    d = Path(args.work) / f"sphere{rings}"
    log(f"== sphere, {rings} rings")
    iv = run_ivray(["--sphere", str(rings), "--size", args.size, "--dump", str(d), "--reps", str(args.reps)])
    c = run_direct(d, args.reps) if DIRECT else {}
    rays = iv["rays"]
    ns = lambda s: s / rays * 1e9 if s is not None else None
    ck = lambda k: c.get(k)
    return {
        "triangles": int(iv["triangles"]),
        "rays": int(rays),
        "hit_fraction": iv["hits"] / rays,
        "ivray_single_ns": ns(iv["trace1_s"]),
        "ivray_packet_ns": ns(iv["packet_trace1_s"]),
        "ivray_single_speedup": iv["trace1_s"] / iv["traceN_s"],
        "ivray_packet_speedup": iv["packet_trace1_s"] / iv["packet_traceN_s"],
        "embree_single_ns": ns(ck("trace1_s")),
        "embree_packet16_ns": ns(ck("packet16_trace1_s")),
        "embree_single_speedup": ck("trace1_s") / ck("traceN_s") if c else None,
        "embree_packet16_speedup": ck("packet16_trace1_s") / ck("packet16_traceN_s") if c else None,
        "build_ivray_ms": iv["build_ms"],
        "build_embree_ms": ck("build_ms"),
        "threads": int(iv["threads"]),
    }


def scaling_table(rows):
    n = rows[0]["threads"] if rows else 2
    f = lambda x, p=1: "–" if x is None else f"{x:.{p}f}"
    lines = [
        f"| triangles | hit | ns/ray, 1 thread: ivray single / packet — Embree 1 / 16 | 1 → {n} threads speed-up: "
        "ivray single / packet — Embree 1 / 16 | build ms (all cores): ivray / Embree |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['triangles']} | {100 * r['hit_fraction']:.0f} % "
            f"| {f(r['ivray_single_ns'])} / {f(r['ivray_packet_ns'])} — {f(r['embree_single_ns'])} / "
            f"{f(r['embree_packet16_ns'])} "
            f"| {f(r['ivray_single_speedup'], 2)} / {f(r['ivray_packet_speedup'], 2)} — "
            f"{f(r['embree_single_speedup'], 2)} / {f(r['embree_packet16_speedup'], 2)} "
            f"| {f(r['build_ivray_ms'])} / {f(r['build_embree_ms'])} |")
    return "\n".join(lines)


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


def fmt(x, p=2):
    return "–" if x is None or x != x else f"{x:.{p}f}"


def ratio(a, b):
    return "–" if a is None or b is None or b != b or b == 0 else f"{a / b:.2f}×"


def table(results):
    n = results[0]["threads"] if results else 2
    lines = [
        "| case | triangles | rays (hit %) | camera, 1 thread Mrays/s: ivray single / packet — Embree 1 / 8 / 16 "
        "| ivray single ÷ Embree 1 | ivray packet ÷ Embree 1; ÷ best packet "
        "| shadow rays, 1 thread: ivray occluded_many — Embree Occluded1 / 16 (ivray ÷ Occ1) "
        "| random rays, 1 thread: ivray / Embree 1 (ratio) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        best = max([x for x in (r["embree_packet8"], r["embree_packet16"]) if x is not None], default=None)
        lines.append(
            f"| {r['case']} | {r['triangles']} | {r['rays']} ({100 * r['hit_fraction']:.0f} %) "
            f"| {fmt(r['ivray_single'])} / {fmt(r['ivray_packet'])} — {fmt(r['embree_single'])} / "
            f"{fmt(r['embree_packet8'])} / {fmt(r['embree_packet16'])} "
            f"| **{ratio(r['ivray_single'], r['embree_single'])}** "
            f"| {ratio(r['ivray_packet'], r['embree_single'])}; {ratio(r['ivray_packet'], best)} "
            f"| {fmt(r['ivray_occluded'])} — {fmt(r['embree_occluded'])} / {fmt(r['embree_occluded16'])} "
            f"({ratio(r['ivray_occluded'], r['embree_occluded'])}) "
            f"| {fmt(r['ivray_random'])} / {fmt(r['embree_random'])} ({ratio(r['ivray_random'], r['embree_random'])}) |"
        )
    lines += [
        "",
        f"| case | per CPU s, 1 thread: ivray single / packet / occluded / random — Embree 1 / 16 / Occluded1 / random "
        f"| {n} threads Mrays/s: ivray single / packet / occluded / random — Embree 1 / 16 / Occluded1 / random "
        "| agreement with Embree C: camera masks, shadow answers, random masks; embreex camera |",
        "|---|---:|---:|---|",
    ]
    for r in results:
        c = lambda k: "–" if r.get(k) is None else str(int(r[k]))
        agree = f"{c('embreec_mask_disagree')}, {c('embree_shadow_disagree')}, {c('embree_random_mask_disagree')} differ"
        if r.get("mask_disagree") is not None:
            agree += (f"; embreex {r['mask_disagree']} masks, {r['prim_disagree']} prim ids differ, "
                      f"t rel. ≤ {r['t_rel_max']:.0e}")
        lines.append(
            f"| {r['case']} "
            f"| {fmt(r['ivray_single_cpu'])} / {fmt(r['ivray_packet_cpu'])} / {fmt(r['ivray_occluded_cpu'])} / "
            f"{fmt(r['ivray_random_cpu'])} — {fmt(r['embree_single_cpu'])} / {fmt(r['embree_packet16_cpu'])} / "
            f"{fmt(r['embree_occluded_cpu'])} / {fmt(r['embree_random_cpu'])} "
            f"| {fmt(r['ivray_single_nt'])} / {fmt(r['ivray_packet_nt'])} / {fmt(r['ivray_occluded_nt'])} / "
            f"{fmt(r['ivray_random_nt'])} — {fmt(r['embree_single_nt'])} / {fmt(r['embree_packet16_nt'])} / "
            f"{fmt(r['embree_occluded_nt'])} / {fmt(r['embree_random_nt'])} "
            f"| {agree} |"
        )
    lines += [
        "",
        "| case | build ms, all cores: ivray / Embree (ratio) | build ms, 1 core: ivray / Embree (ratio) "
        "| ivray build CPU ms | ivray accel B/tri | build RSS peak / kept B/tri: ivray — Embree "
        "| Embree kept − its vertex+index copy B/tri | ivray as rendered: 1 thread / all Mrays/s; build ms |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        scene = "–"
        if r["scene_ivray_1t_mrays"] is not None:
            scene = (f"{fmt(r['scene_ivray_1t_mrays'])} / {fmt(r['scene_ivray_nt_mrays'])}; "
                     f"{fmt(r['scene_ivray_build_ms'], 1)}")
        kept = r["embree_build_kept_bytes_per_tri"]
        buf = r["embree_buffers_bytes_per_tri"]
        lines.append(
            f"| {r['case']} | {fmt(r['build_ivray_ms'], 1)} / {fmt(r['build_embree_ms'], 1)} "
            f"({ratio(r['build_ivray_ms'], r['build_embree_ms'])}) "
            f"| {fmt(r['build_ivray_ms_1core'], 1)} / {fmt(r['build_embree_ms_1core'], 1)} "
            f"({ratio(r['build_ivray_ms_1core'], r['build_embree_ms_1core'])}) "
            f"| {fmt(r['build_ivray_cpu_ms'], 1)} | {fmt(r['ivray_accel_bytes_per_tri'], 1)} "
            f"| {fmt(r['ivray_build_peak_bytes_per_tri'], 0)} / {fmt(r['ivray_build_kept_bytes_per_tri'], 0)} — "
            f"{fmt(r['embree_build_peak_bytes_per_tri'], 0)} / {fmt(kept, 0)} "
            f"| {fmt(None if kept is None or buf is None else kept - buf, 0)} | {scene} |"
        )
    return "\n".join(lines)


def check_json(results, ivray_only):
    """The --json contract: every case has the REQUIRED fields, ivray's as positive numbers
    (and Embree's too unless --ivray-only). Exits loudly otherwise."""
    bad = []
    for r in results:
        for k in REQUIRED:
            if k not in r:
                bad.append(f"{r.get('case')}: {k} missing")
            elif k != "case" and (k.startswith("embree") or k == "build_embree_ms"):
                if not ivray_only and not (isinstance(r[k], (int, float)) and r[k] > 0):
                    bad.append(f"{r['case']}: {k} = {r[k]!r}")
            elif k != "case" and not (isinstance(r[k], (int, float)) and r[k] > 0):
                bad.append(f"{r['case']}: {k} = {r[k]!r}")
    if bad:
        sys.exit("JSON fields missing or not positive:\n  " + "\n  ".join(bad))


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
    ap.add_argument("--ivray-only", action="store_true",
                    help="measure ivray alone (no Embree needed; embree_* fields are null)")
    ap.add_argument("--scaling", action="store_true",
                    help="also the scaling table: the displaced sphere at ≈10k to 1M triangles")
    ap.add_argument("--scaling-rings", default=",".join(map(str, SCALING_RINGS)),
                    help="rings of the scaling spheres, comma-separated")
    ap.add_argument("--trace-dump", help="trace_dump binary to run (default: the release build)")
    ap.add_argument("--embree-build-child", help=argparse.SUPPRESS)
    ap.add_argument("--embree-memory-child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.embree_build_child:
        embree_build_child(args.embree_build_child, args.build_reps)
        return
    if args.embree_memory_child:
        embree_memory_child(args.embree_memory_child)
        return
    if not args.ivray_only:
        if np is None:
            sys.exit("numpy is not installed: pip install numpy embreex (or --ivray-only)")
        try:
            import embreex  # noqa: F401
        except ImportError:
            sys.exit("embreex is not installed: pip install embreex (or --ivray-only)")

    global TRACE_DUMP
    if args.trace_dump:
        TRACE_DUMP = Path(args.trace_dump)
    elif not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "ivray", "--example", "trace_dump"], cwd=ROOT, check=True,
                       stdout=sys.stderr)
    if not TRACE_DUMP.exists():
        sys.exit(f"{TRACE_DUMP} missing: cargo build --release -p ivray --example trace_dump")

    load0 = f"{os.getloadavg()[0]:.2f}"
    if not args.no_c and not args.ivray_only:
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
        # trace_dump --sphere 500 generates the render crate's trace-bench mesh and camera, the
        # triangles and rays that bench dumps (`cargo bench -p render --bench trace -- --dump`).
        d = Path(args.mesh1m_dir)
        argv = ["--sphere", "500", "--size", args.size, "--dump", str(d)]
        results.append(measure("mesh1m (trace bench)", argv, d, args))

    scaling = []
    if args.scaling:
        for rings in [int(x) for x in args.scaling_rings.split(",") if x]:
            scaling.append(measure_scaling(rings, args))

    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    if not commit:  # an exported snapshot (git archive) names its commit in SNAP_COMMIT
        snap = ROOT / "SNAP_COMMIT"
        commit = snap.read_text().strip() if snap.exists() else "?"
    peer = "ivray only" if args.ivray_only else "Embree 4 (C loop: bench/embree_direct.c; embreex for reference)"
    print(f"{peer}, {os.cpu_count()} CPUs, image {args.size}, {args.rounds} rounds × {args.reps} reps, medians; "
          f"ivray at {commit}; load average {load0} at start, {os.getloadavg()[0]:.2f} at end\n")
    print(table(results))
    if scaling:
        print()
        print(scaling_table(scaling))
    check_json(results, args.ivray_only)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
        if scaling:
            Path(args.json).with_suffix(".scaling.json").write_text(json.dumps(scaling, indent=1))


if __name__ == "__main__":
    main()
