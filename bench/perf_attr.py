#!/usr/bin/env python3
"""Where a `perf record` profile of an ivray binary spends its time, through inlining.

The render core inlines almost everything into a few symbols (Scene::intersect, the AVX mesh
traversal), so perf's per-symbol report says little. This script maps every sample's address
back through the inline chain (addr2line -i) to the innermost frame that lies in the project's
own sources, skipping the SIMD wrapper module (render/src/simd.rs) so that a slab test is
charged to the traversal and a packet test to the triangle code, and prints the shares by
function and by source line.

  perf record -F 2000 -o /tmp/p.data target/release/ivray render scene.iv -o /tmp/x.png -q
  python3 bench/perf_attr.py /tmp/p.data target/release/ivray
  python3 bench/perf_attr.py /tmp/p.data target/release/examples/trace_dump --only 'intersect|traverse|mesh_closest'

Needs perf and binutils' addr2line and readelf; the binary must have debug info (the
workspace's release profile has debug = 1).
"""

import argparse
import collections
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", help="perf.data file")
    ap.add_argument("binary", help="the profiled binary (with debug info)")
    ap.add_argument("--root", default=str(ROOT / "crates") + "/",
                    help="source prefix of the project's own frames (default: this checkout's crates/)")
    ap.add_argument("--only", help="regex: keep samples whose perf symbol matches (e.g. the trace)")
    ap.add_argument("--skip", default="simd.rs", help="regex: project files not to charge (default simd.rs)")
    ap.add_argument("--top", type=int, default=25)
    a = ap.parse_args()
    binary = str(Path(a.binary).resolve())
    only = re.compile(a.only) if a.only else None
    skip = re.compile(a.skip) if a.skip else None

    script = subprocess.run(["perf", "script", "-i", a.data, "-F", "ip,sym,dso"], capture_output=True,
                            text=True, check=True).stdout
    total = 0
    by_sym = collections.Counter()
    ips = collections.Counter()
    name = Path(binary).name
    for line in script.splitlines():
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        total += 1
        ip, rest = parts
        dso = rest.rsplit("(", 1)[-1].rstrip(")")
        sym = rest.rsplit("(", 1)[0].strip()
        if not dso.endswith("/" + name):
            by_sym[f"[{Path(dso).name}] {sym}"] += 1
            continue
        by_sym[sym] += 1
        if only and not only.search(sym):
            continue
        ips[int(ip, 16)] += 1

    # Runtime addresses to file addresses: the executable mapping's start and file offset, and
    # the segment's vaddr − offset from the program headers.
    mm = subprocess.run(["perf", "script", "-i", a.data, "--show-mmap-events"], capture_output=True,
                        text=True).stdout
    base = None
    for line in mm.splitlines():
        if "PERF_RECORD_MMAP" in line and "r-xp" in line and line.rstrip().endswith("/" + name):
            m = re.search(r"\[(0x[0-9a-f]+)\((0x[0-9a-f]+)\) @ (0x[0-9a-f]+)", line)
            if m:
                base = int(m.group(1), 16) - int(m.group(3), 16)
                break
    if base is None:
        raise SystemExit(f"no executable mapping of {name} in {a.data}")
    delta = 0
    for line in subprocess.run(["readelf", "-lW", binary], capture_output=True, text=True).stdout.splitlines():
        f = line.split()
        if f and f[0] == "LOAD" and "E" in f[6:-1]:
            delta = int(f[2], 16) - int(f[1], 16)
    addrs = {ip: ip - base + delta for ip in ips}

    out = subprocess.run(["addr2line", "-a", "-i", "-f", "-C", "-e", binary] + [hex(v) for v in addrs.values()],
                         capture_output=True, text=True).stdout.splitlines()
    frames, cur, i = {}, None, 0
    while i < len(out):
        if out[i].startswith("0x"):
            cur = int(out[i], 16)
            frames[cur] = []
            i += 1
            continue
        frames[cur].append((out[i], out[i + 1] if i + 1 < len(out) else "?"))
        i += 2

    by_func = collections.Counter()
    by_line = collections.Counter()
    for ip, n in ips.items():
        fr = frames.get(addrs[ip], [])
        pick = next(((f, l) for f, l in fr if a.root in l and not (skip and skip.search(l))), None)
        if pick is None:
            pick = fr[0] if fr else ("?", "?")
        func, loc = pick
        by_func[re.sub(r"::\{\{closure\}\}", "", func)] += n
        by_line[loc.split(a.root)[-1].split(" ")[0]] += n

    kept = sum(ips.values())
    print(f"samples: {total}; attributed below: {kept} ({100 * kept / max(total, 1):.1f} %)")
    print("\n-- perf symbols, % of all samples")
    for s, c in by_sym.most_common(a.top):
        print(f"{100 * c / total:6.2f}%  {s}")
    print("\n-- innermost project function through inlining, % of attributed samples")
    for s, c in by_func.most_common(a.top):
        print(f"{100 * c / max(kept, 1):6.2f}%  {s}")
    print("\n-- project source line, % of attributed samples")
    for s, c in by_line.most_common(a.top):
        print(f"{100 * c / max(kept, 1):6.2f}%  {s}")


if __name__ == "__main__":
    main()
