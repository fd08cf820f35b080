#!/usr/bin/env python3
"""The whole-process benchmark: `dispbake bake` as a user runs it, timed
from the outside (wall time of the process, median of N runs after a
warm-up), with the stage times from each run's report.json, written to
reports/bench-e2e.md with the machine line and the commit.

    cargo build --release && python3 benches/e2e.py [--runs 9] [--size 2048]
        [--blender]        also time Blender's whole bake of the same pair
        [--baseline BIN]   also time another dispbake binary (an earlier
                           commit's), its runs interleaved with this one's

The pair is the bunny of tests/data (69451 / 1698), default padding.
"""
import argparse
import json
import os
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


def commit(report):
    """HEAD, and whether tracked files differ from it (the report this run
    rewrites aside)."""
    out = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short=12", "HEAD"],
                         capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no",
                            "--", ".", ":(exclude)" + os.path.relpath(os.path.abspath(report), ROOT)],
                           capture_output=True, text=True).stdout.strip()
    return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def run_once(size, out, binary=BIN):
    """Wall time (ms), the stage times of report.json and the process's
    peak resident set (MiB)."""
    start = time.perf_counter()
    p = subprocess.Popen([binary, "bake", "--high", HIGH, "--low", LOW, "--size", str(size),
                          "--out", out], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    stderr = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    wall = (time.perf_counter() - start) * 1e3
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        sys.exit(f"dispbake failed: {stderr}")
    with open(os.path.join(out, "report.json")) as f:
        return wall, json.load(f)["timings_ms"], usage.ru_maxrss / 1024


def base_label(path):
    """The baseline as given, with the commit it was built from where its
    folder is a checkout."""
    out = subprocess.run(["git", "-C", os.path.dirname(os.path.abspath(path)), "rev-parse",
                          "--short=12", "HEAD"], capture_output=True, text=True)
    rev = out.stdout.strip()
    return f"{path}" + (f" (checkout at {rev})" if out.returncode == 0 and rev else "")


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
    ap.add_argument("--baseline", help="another dispbake binary to time beside this one")
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "bench-e2e.md"))
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")
        run_once(a.size, out)  # warm-up: page cache, first touches
        runs, base_runs = [], []
        if a.baseline:
            run_once(a.size, out, a.baseline)
        for i in range(a.runs):
            # Each binary goes first in every other pair of runs: the
            # first of two runs in a row is the slower on this machine.
            if a.baseline and i % 2:
                base_runs.append(run_once(a.size, out, a.baseline))
            runs.append(run_once(a.size, out))
            if a.baseline and not i % 2:
                base_runs.append(run_once(a.size, out, a.baseline))
        walls = [w for w, _, _ in runs]
        stages = {s: statistics.median(t.get(s, 0.0) for _, t, _ in runs) for s in STAGES}
        peak = max(m for _, _, m in runs)
        base = None
        if base_runs:
            base = ([w for w, _, _ in base_runs],
                    {s: statistics.median(t.get(s, 0.0) for _, t, _ in base_runs) for s in STAGES},
                    max(m for _, _, m in base_runs))
        blender = None
        if a.blender:
            blender_once(min(a.size, 256), tmp)
            blender = [blender_once(a.size, tmp) for _ in range(3)]
    med = statistics.median(walls)
    lines = [
        "# The whole process: `dispbake bake` from the outside",
        "",
        f"- Made by: `python3 benches/e2e.py --runs {a.runs} --size {a.size}{' --blender' if a.blender else ''}{' --baseline ' + base_label(a.baseline) if a.baseline else ''}`",
        f"- Commit: {commit(a.out)}",
        f"- Machine: {machine()}",
        f"- Pair: the bunny of `tests/data` (69451 / 1698 triangles), {a.size}x{a.size}, default padding (16 rings), default outputs (EXR RLE, PNG16, JSON).",
        f"- Wall time of the process, median of {a.runs} runs after a warm-up: **{med:.0f} ms** (min {min(walls):.0f}, max {max(walls):.0f}).",
        f"- Peak resident set, the largest of the runs: **{peak:.0f} MiB**.",
        "",
    ]
    if base:
        bwalls, bstages, bpeak = base
        bmed0 = statistics.median(bwalls)
        lines += [
            f"- Baseline: `{base_label(a.baseline)}`, its runs interleaved with these (each going first in every other pair): median **{bmed0:.0f} ms** (min {min(bwalls):.0f}, max {max(bwalls):.0f}); this commit takes **{med / bmed0:.2f}** of its time. Its peak resident set: {bpeak:.0f} MiB.",
            "",
            "| stage (report.json `timings_ms`, medians) | baseline ms | ms | ratio |",
            "| --- | --- | --- | --- |",
        ]
        for s in STAGES:
            ratio = stages[s] / bstages[s] if bstages[s] else float("nan")
            lines.append(f"| {s} | {bstages[s]:.1f} | {stages[s]:.1f} | {ratio:.2f} |")
        lines.append(f"| whole process (wall) | {bmed0:.1f} | {med:.1f} | {med / bmed0:.2f} |")
    else:
        lines += ["| stage (report.json `timings_ms`, medians) | ms |", "| --- | --- |"]
        for s in STAGES:
            lines.append(f"| {s} | {stages[s]:.1f} |")
        lines.append(f"| whole process (wall) | {med:.1f} |")
    lines.append("")
    lines.append("`output` is padding plus encoding; each file is written to its temporary name by a thread of its own as soon as it is encoded, so `encode` holds part of the writing; the rest (the report, syncing the files together, the renames, removing the set they replace) is in the wall time only.")
    if blender:
        bmed = statistics.median(blender)
        lines += ["", f"Blender 3.4's whole process on the same pair and machine (`tools/blender_bake.py`, the same size, median of {len(blender)} runs): **{bmed:.0f} ms**, {bmed / med:.1f} times dispbake's."]
    text = "\n".join(lines) + "\n"
    with open(a.out, "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
