#!/usr/bin/env python3
"""The whole-process benchmark: `dispbake bake` as a user runs it, timed
from the outside (wall time of the process, median of N runs after a
warm-up), with the stage times from each run's report.json, written to
reports/bench-e2e.md with the machine line and the commit.

    cargo build --release && python3 benches/e2e.py [--runs 9] [--size 2048]
        [--blender]    also time Blender's whole bake of the same pair

The pair is the bunny of tests/data (69451 / 1698), default padding.
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "dispbake")
HIGH = os.path.join(ROOT, "tests", "data", "stanford-bunny.obj")
LOW = os.path.join(ROOT, "tests", "data", "bunny_low.obj")
STAGES = ["load", "tree", "setup", "raster", "padding", "encode", "output"]


def machine():
    cpu = "unknown CPU"
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    with open("/proc/meminfo") as f:
        mem = int(f.readline().split()[1]) / 1048576
    return f"{os.cpu_count()} cores of an `{cpu}`, {mem:.0f} GiB"


def commit():
    out = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short=12", "HEAD"],
                         capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def run_once(size, out):
    start = time.perf_counter()
    p = subprocess.run([BIN, "bake", "--high", HIGH, "--low", LOW, "--size", str(size),
                        "--out", out], capture_output=True, text=True)
    wall = (time.perf_counter() - start) * 1e3
    if p.returncode != 0:
        sys.exit(f"dispbake failed: {p.stderr}")
    with open(os.path.join(out, "report.json")) as f:
        return wall, json.load(f)["timings_ms"]


def blender_once(size, out):
    script = os.path.join(ROOT, "tools", "blender_bake.py")
    start = time.perf_counter()
    p = subprocess.run(["blender", "-b", "--factory-startup", "-P", script, "--",
                        "--high", HIGH, "--low", LOW, "--size", str(size), "--out",
                        os.path.join(out, "blender.exr")], capture_output=True, text=True)
    wall = (time.perf_counter() - start) * 1e3
    if p.returncode != 0:
        sys.exit(f"blender failed: {p.stdout[-2000:]} {p.stderr[-2000:]}")
    return wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--blender", action="store_true")
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "bench-e2e.md"))
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")
        run_once(a.size, out)  # warm-up: page cache, first touches
        runs = [run_once(a.size, out) for _ in range(a.runs)]
        walls = [w for w, _ in runs]
        stages = {s: statistics.median(t.get(s, 0.0) for _, t in runs) for s in STAGES}
        # The largest peak resident set of any run so far (KiB), before
        # Blender's runs join the children.
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        blender = None
        if a.blender:
            blender_once(min(a.size, 256), tmp)
            blender = [blender_once(a.size, tmp) for _ in range(3)]
    med = statistics.median(walls)
    lines = [
        "# The whole process: `dispbake bake` from the outside",
        "",
        f"- Made by: `python3 benches/e2e.py --runs {a.runs} --size {a.size}{' --blender' if a.blender else ''}`",
        f"- Commit: {commit()}",
        f"- Machine: {machine()}",
        f"- Pair: the bunny of `tests/data` (69451 / 1698 triangles), {a.size}x{a.size}, default padding (16 rings), default outputs (EXR RLE, PNG16, JSON).",
        f"- Wall time of the process, median of {a.runs} runs after a warm-up: **{med:.0f} ms** (min {min(walls):.0f}, max {max(walls):.0f}).",
        f"- Peak resident set, the largest of the runs: **{peak:.0f} MiB**.",
        "",
        "| stage (report.json `timings_ms`, medians) | ms |",
        "| --- | --- |",
    ]
    for s in STAGES:
        lines.append(f"| {s} | {stages[s]:.1f} |")
    lines.append(f"| whole process (wall) | {med:.1f} |")
    lines.append("")
    lines.append("`output` is padding plus encoding; writing the files (after the report is made) is in the wall time only.")
    if blender:
        bmed = statistics.median(blender)
        lines += ["", f"Blender 3.4's whole process on the same pair and machine (`tools/blender_bake.py`, the same size, median of {len(blender)} runs): **{bmed:.0f} ms**, {bmed / med:.1f} times dispbake's."]
    text = "\n".join(lines) + "\n"
    with open(a.out, "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
