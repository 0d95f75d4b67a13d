"""Reads the timed rounds bench/lib.sh's `timed_rounds` wrote and prints their table.

`load(out, runs)` returns per command the wall times and CPU (user + system) times of rounds
1..runs and their medians; it prints the Markdown table of them first.
"""
import json
import statistics


def load(out, runs):
    wall, cpu = {}, {}
    for r in range(1, runs + 1):
        with open(f"{out}/round_{r}.json") as f:
            for res in json.load(f)["results"]:
                wall.setdefault(res["command"], []).append(res["times"][0])
                cpu.setdefault(res["command"], []).append(res["user"] + res["system"])
    med = {k: statistics.median(v) for k, v in wall.items()}
    cmed = {k: statistics.median(v) for k, v in cpu.items()}
    print("| command | runs | wall median s | wall min–max s | CPU (user+sys) median s |")
    print("|---|---:|---:|---:|---:|")
    for k, v in wall.items():
        print(f"| {k} | {len(v)} | {med[k]:.3f} | {min(v):.3f}–{max(v):.3f} | {cmed[k]:.3f} |")
    print()
    return wall, cpu, med, cmed
