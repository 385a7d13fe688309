"""Wall time of the paper preset's whole `floorcal calibrate` command, with a breakdown.

`floorcal calibrate LOG --preset paper --out DIR` on the default 350 s session
(`floorcal simulate --out LOG --seed 1`): start-up, imports, reading the log,
1600 evaluations of I(m), writing every result file. Target (issue: paper
preset speed): the whole command in 8 s or less, one evaluation 3 ms or less,
on the 2-core machine.

Each run is a fresh interpreter, as a user's shell would start it. The whole
command is timed as it is; the breakdown comes from separate runs of the same
command in a driver that first imports every module the command imports (so
imports are one phase, wherever the command imports them) and then times the
calibration's phases. The machine's load average is printed: other work on it
slows every figure.

Run: python benchmarks/bench_paper_command.py [--runs 5] [--log LOG.mcap]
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

# Runs the command in this interpreter, timing its phases; prints them as JSON on the
# last line of stdout. argv: the modules to import first (JSON), then the command's args.
DRIVER = r"""
import importlib, json, sys, time, warnings
start = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    for name in json.loads(sys.argv[1]):
        try:
            importlib.import_module(name)
        except Exception:
            pass
phases = {"imports": time.perf_counter() - start}
counts = {}

def timed(owner, attr, label):
    inner = getattr(owner, attr)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            phases[label] = phases.get(label, 0.0) + time.perf_counter() - t0
            counts[label] = counts.get(label, 0) + 1
    setattr(owner, attr, wrapper)

from floorcal.calib import engine, objective, spso
from floorcal.cli import calibrate
from floorcal.log import mcap_io
from floorcal.cli.main import main
timed(mcap_io, "read_session", "reading the log")
timed(engine.Calibrator, "fit", "fit")
timed(engine.Calibrator, "prepare", "preparing")
timed(engine.Calibrator, "_objective", "preparing")
timed(spso.SPSO2011, "maximise", "swarm")
timed(objective.MapObjective, "information", "objective")
timed(calibrate, "write_results", "writing results")
code = main(sys.argv[2:])
phases["total"] = time.perf_counter() - start
print(json.dumps({"phases": phases, "counts": counts, "code": code}))
"""

SWARM_EVALUATIONS = 40 * 40  # the paper preset's swarm
TARGET_S = 8.0  # the whole command
TARGET_MS = 3.0  # one evaluation

# Lists the modules the command imports, in the order it imports them.
PROBE = r"""
import json, sys
from floorcal.cli.main import main
main(sys.argv[1:])
print(json.dumps(list(sys.modules)))
"""


def run(code: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *code], check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, done.stdout.strip().splitlines()[-1]


def summary(values: list[float], unit: str = "s") -> str:
    return f"best {min(values):.2f} {unit}, median {statistics.median(values):.2f} {unit}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs of each kind (default 5)")
    parser.add_argument("--log", type=Path, help="session log (default: simulate seed 1)")
    args = parser.parse_args()
    floorcal = ["-m", "floorcal.cli.main"]
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log or Path(tmp) / "s1.mcap"
        if args.log is None:
            run([*floorcal, "simulate", "--out", str(log), "--seed", "1"])
        command = ["calibrate", str(log), "--preset", "paper", "--out", str(Path(tmp) / "out"),
                   "--quiet", "--force"]  # fmt: skip
        _, modules = run(["-c", PROBE, *command, "--set", "generations=1"])  # compile caches
        print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
        walls = [run([*floorcal, *command])[0] for _ in range(args.runs)]
        print(f"floorcal calibrate {log.name} --preset paper (whole command, {args.runs} runs): "
              f"{summary(walls)}")  # fmt: skip
        phases: dict[str, list[float]] = {}
        calls = 0
        for _ in range(args.runs):
            wall, line = run(["-c", DRIVER, modules, *command])
            result = json.loads(line)
            p = result["phases"]
            calls = result["counts"]["objective"]
            rows = {
                "start-up and imports": wall - p["total"] + p["imports"],
                "reading the log": p["reading the log"],
                "preparing (problem, objective)": p["preparing"],
                f"swarm ({SWARM_EVALUATIONS} evaluations, SPSO)": p["swarm"],
                "the result's map and history": p["fit"] - p["preparing"] - p["swarm"],
                "writing results": p["writing results"],
            }
            rows["other"] = wall - sum(rows.values())
            rows["whole command"] = wall
            rows["per swarm evaluation (ms)"] = 1e3 * p["swarm"] / SWARM_EVALUATIONS
            rows["per I(m) call (ms)"] = 1e3 * p["objective"] / calls
            for key, value in rows.items():
                phases.setdefault(key, []).append(value)
        print(f"breakdown ({args.runs} runs of the same command in a timing driver; "
              f"{calls} I(m) calls in all):")  # fmt: skip
        for key, values in phases.items():
            unit = "ms" if key.startswith("per") else "s"
            print(f"  {key:36s} {summary(values, unit)}")
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
        evaluation = phases["per swarm evaluation (ms)"]
        print(f"target: whole command <= {TARGET_S:g} s (best {min(walls):.2f} s), one swarm "
              f"evaluation <= {TARGET_MS:g} ms (best {min(evaluation):.2f} ms)")  # fmt: skip


if __name__ == "__main__":
    main()
