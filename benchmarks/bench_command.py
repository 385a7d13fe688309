"""Wall time, peak memory and the profile of whole `floorcal` commands.

Each run is a fresh interpreter, as a user's shell would start it:

- `floorcal demo` (simulate a 350 s drive, classify its floors, calibrate, write);
- `floorcal calibrate` with the default preset of a 350 s and a 30 s simulated
  session (two floors, two lasers; `floorcal simulate --seed 1 [--duration 30]`);
- `floorcal calibrate --preset paper` of the 350 s session.

For each: the whole command's wall time (best and median of ``--runs``), its peak
resident memory, and where the time went: start-up and imports, reading the log,
every stage of the fit as the result's own `stage_seconds` give it (prepare, swarm,
refine, spread, checks, report maps), and writing the results. Before the timed runs
each command runs once (numba's compile cache; the first run after an install
compiles, see docs/calibration.md). The machine's load average is printed: other
work on it slows every figure.

Targets (issue: the default calibration in 20 seconds): demo <= 30 s, the 350 s
session <= 20 s, the 30 s session <= 5 s, the paper preset <= 6 s (its fit <= 4 s),
peak memory of the default on the 350 s session <= 400 MB.
Run: python benchmarks/bench_command.py [--runs 3] [--only demo default350 default30 paper]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Runs a floorcal command in this interpreter and prints, as JSON on the last line of
# stdout, the time to import the CLI, the time spent reading the log and writing the
# results, and the peak resident memory. argv: the command's arguments.
DRIVER = r"""
import json, resource, sys, time
start = time.perf_counter()
import floorcal.sim
from floorcal.cli import calibrate
from floorcal.cli.main import main
from floorcal.log import mcap_io
phases = {"start-up and imports": time.perf_counter() - start}

def timed(owner, attr, label):
    inner = getattr(owner, attr)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            phases[label] = phases.get(label, 0.0) + time.perf_counter() - t0
    setattr(owner, attr, wrapper)

timed(mcap_io, "read_session", "reading the log")
timed(floorcal.sim, "simulate", "simulating the drive")
timed(calibrate, "write_results", "writing results")  # demo writes through calibrate's too
if sys.argv[1] == "demo":
    from floorcal.classify.runtime import LogClassifier
    timed(LogClassifier, "classify_session", "classifying the floors")
    timed(mcap_io, "write_session", "writing the log")
code = main(sys.argv[1:])
phases["in the interpreter"] = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"phases": phases, "code": code, "peak_mb": peak}))
"""

TARGETS = {"demo": 30.0, "default350": 20.0, "default30": 5.0, "paper": 6.0}
PAPER_FIT_S = 4.0
MEMORY_MB = 400.0


def run(args: list[str]) -> tuple[float, dict]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", DRIVER, *args], check=True,
                          capture_output=True, text=True)  # fmt: skip
    return time.perf_counter() - t0, json.loads(done.stdout.strip().splitlines()[-1])


def floorcal(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "floorcal.cli.main", *args], check=True,
                   capture_output=True)  # fmt: skip


def summary(values: list[float], unit: str = "s") -> str:
    return f"best {min(values):6.2f} {unit}, median {statistics.median(values):6.2f} {unit}"


def measure(name: str, command: list[str], out: Path, runs: int) -> dict[str, float]:
    run(command)  # compile caches, page cache
    walls: list[float] = []
    peaks: list[float] = []
    rows: dict[str, list[float]] = {}
    for _ in range(runs):
        wall, result = run(command)
        walls.append(wall)
        peaks.append(result["peak_mb"])
        phases = result["phases"]
        stages = json.loads((out / "calibration.json").read_text())["stage_seconds"]
        row = {"start-up and imports": wall - phases["in the interpreter"]
               + phases["start-up and imports"]}  # fmt: skip
        for key in ("simulating the drive", "classifying the floors", "writing the log",
                    "reading the log"):  # fmt: skip
            if key in phases:
                row[key] = phases[key]
        row.update({f"fit: {stage}": seconds for stage, seconds in stages.items()})
        row["writing results"] = phases["writing results"]
        row["other"] = wall - sum(row.values())
        for key, value in row.items():
            rows.setdefault(key, []).append(value)
    print(f"\n{name}: {' '.join(command)}")
    print(f"  whole command ({runs} runs)        {summary(walls)}; peak memory "
          f"{max(peaks):.0f} MB")  # fmt: skip
    for key, values in rows.items():
        print(f"  {key:32s} {summary(values)}")
    fit = sum(statistics.median(v) for k, v in rows.items() if k.startswith("fit: "))
    data = json.loads((out / "calibration.json").read_text())
    swarm = statistics.median(rows["fit: swarm"])
    evaluations = data["settings"]["generations"] * data["settings"]["swarm_size"]
    print(f"  per swarm evaluation             {1e3 * swarm / evaluations:.2f} ms "
          f"({evaluations} in {swarm:.2f} s, median); {data['evaluations']} evaluations "
          f"over all stages")  # fmt: skip
    return {"wall": min(walls), "peak": max(peaks), "fit": fit}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="timed runs of each (default 3)")
    parser.add_argument("--only", nargs="+", choices=list(TARGETS), default=list(TARGETS))
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        logs = {350: root / "s350.mcap", 30: root / "s30.mcap"}
        floorcal("simulate", "--out", str(logs[350]), "--seed", "1")
        floorcal("simulate", "--out", str(logs[30]), "--seed", "1", "--duration", "30")
        out = root / "out"
        commands = {
            "demo": ["demo", "--out", str(out), "--force"],
            "default350": ["calibrate", str(logs[350]), "--out", str(out), "--force"],
            "default30": ["calibrate", str(logs[30]), "--out", str(out), "--force"],
            "paper": ["calibrate", str(logs[350]), "--preset", "paper", "--out", str(out),
                      "--force"],
        }
        for name in args.only:
            results[name] = measure(name, commands[name], out, args.runs)
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")
    for name, r in results.items():
        line = f"target {name}: whole command <= {TARGETS[name]:g} s (best {r['wall']:.2f} s)"
        if name == "paper":
            line += f", fit <= {PAPER_FIT_S:g} s (median {r['fit']:.2f} s)"
        if name == "default350":
            line += f", peak memory <= {MEMORY_MB:g} MB ({r['peak']:.0f} MB)"
        print(line)


if __name__ == "__main__":
    main()
