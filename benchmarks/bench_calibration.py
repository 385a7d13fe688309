"""Accuracy, optimality and honesty of the calibration on simulated sessions with truth.

For each world and seed: simulate a session (350 s, two floors, two lasers; the corridor:
600 s, three floors, lasers whose stamps are 60 and 30 ms late, :data:`SETUPS`), calibrate
it with each preset and print, against the simulator's truth (floorcal.truth):

- every parameter's error, with its reported spread (±) and whether it is determined;
- the optimality gap: the optimised objective at the result minus at the true
  parameters, on the same scans (>= 0: the optimiser reached at least the truth's value);
- the worst wheel error (%), laser x/y error (mm), yaw error (deg) and time offset error
  (ms; an offset not calibrated counts as its whole truth), the objective the default
  chose and why, and the time;

then, per preset over all sessions, the fraction of parameter errors within 1x and 2x
their reported ±, and the consistency S(i) (eq. 10) between two seeds of one world.

Targets (default preset): gap >= 0 on every session; worst wheel error <= 0.10 %, laser
x/y <= 0.3 mm; errors within 1x / 2x their ± at least 68 % / 90 % and at most 99 % / 100 %,
the median error / ± between 0.5 and 1.
Corridor targets (default): worst wheel error <= 0.2 %, laser x/y <= 1 mm, time offsets
within 3 ms, every error within 2x its ±.
Run: python benchmarks/bench_calibration.py [--worlds paper_room l_office corridor]
     [--seeds 1 2 3 4 5] [--runs default paper]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import CalibrationResult, Calibrator
from floorcal.calib.objectives import objective_for
from floorcal.calib.params import truth_of
from floorcal.cli.compare import consistency
from floorcal.log.mcap_io import read_session, write_session
from floorcal.robot.calibration import Calibration
from floorcal.sim.simulate import DEFAULT_LASERS, SimConfig, simulate
from floorcal.sim.world import builtin_world_path, load_world

# Worlds whose sessions differ from the default 350 s: the corridor's drive is 600 s and
# its lasers' scans are stamped 60 ms and 30 ms after they were measured (a USB laser's
# latency), so the calibration must find both time offsets on its own.
SETUPS: dict[str, dict] = {
    "corridor": {
        "duration": 600.0,
        "lasers": {m.name: {"x": m.x, "y": m.y, "yaw": m.yaw, "time_offset": m.time_offset,
                            "latency": latency}
                   for m, latency in zip(DEFAULT_LASERS, (0.060, 0.030), strict=True)},
    },
}  # fmt: skip

RUNS = {
    "default": ("default", {}),
    "paper": ("paper", {}),
    "paper+rays": ("paper", {"projection": "rays"}),
    "thinness": ("default", {"objective": "thinness"}),  # the objective for long drives
}


def _error(name: str, value: float, true: float) -> tuple[float, str]:
    """The error in the benchmark's units: % for wheels, mm for x/y, deg for yaw."""
    key = name.rsplit(".", 1)[1]
    if key == "yaw":
        return math.degrees(math.remainder(value - true, 2 * math.pi)), "deg"
    if key in ("x", "y"):
        return 1000 * (value - true), "mm"
    if key == "time_offset":
        return 1000 * (value - true), "ms"
    return 100 * (value / true - 1), "%"


def measure(session_path: Path, run: str) -> dict:
    session = read_session(session_path)
    truth = truth_of(session)
    assert truth is not None
    preset, overrides = RUNS[run]
    config = load_robot_config(None)
    settings = settings_for(preset, config, overrides)
    calibrator = Calibrator(config, settings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        result: CalibrationResult = calibrator.fit(session)
        wall = time.perf_counter() - t0
        problem = calibrator.prepare(session)
    final = problem.refinement() if settings.refine_evaluations else problem
    objective = objective_for(final, result.settings)  # the objective it optimised
    x_true = problem.space.vector(truth)
    at_result, at_truth = objective(np.stack([result.x, x_true]))
    rows = []
    for name, value, true, spread in zip(problem.space.names, result.x, x_true, result.spread,
                                         strict=True):  # fmt: skip
        error, unit = _error(name, value, true)
        sd = abs(_error(name, true + spread, true)[0]) if spread > 0 else math.nan
        determined = result.determination[name].determined
        rows.append((name, error, sd, unit, determined))
    offsets = {j: truth.pose_of(j).time_offset for j in truth.lasers}
    for scan in result.time_offset_scans:  # an offset not calibrated: its error is the truth's
        if not scan.found:
            rows.append((f"{scan.laser}.time_offset", -1000 * offsets[scan.laser], math.nan,
                         "ms", False))  # fmt: skip
    choice = result.checks.get("objective_choice", {}).get("reason", settings.objective)
    return {"result": result.calibration, "rows": rows, "gap": float(at_result - at_truth),
            "truth_value": float(at_truth), "wall": wall, "seconds": result.seconds,
            "choice": choice, "warnings": result.warnings}  # fmt: skip


def summary(m: dict) -> str:
    rows = m["rows"]
    wheel = max(abs(e) for _, e, _, u, _ in rows if u == "%")
    xy = max(abs(e) for _, e, _, u, _ in rows if u == "mm")
    yaw = max(abs(e) for _, e, _, u, _ in rows if u == "deg")
    offset = max((abs(e) for _, e, _, u, _ in rows if u == "ms"), default=0.0)
    rel = 100 * m["gap"] / abs(m["truth_value"]) if m["truth_value"] else math.nan
    z = [abs(e) / sd for _, e, sd, _, d in rows if d and sd > 0]
    median = f"{np.median(z):.2f}" if z else "-"
    return (f"{m['wall']:.1f} s; gap {m['gap']:+.4g} ({rel:+.3f} % of the truth's value); "
            f"worst error {wheel:.3f} % wheels, {xy:.2f} mm laser x/y, {yaw:.3f} deg yaw, "
            f"{offset:.1f} ms time offset; median error / ± {median}; within 2x ± "
            f"{np.mean(np.array(z) <= 2):.0%}; objective {m['choice']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", nargs="+", default=["paper_room", "l_office"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--runs", nargs="+", default=["default", "paper"], choices=list(RUNS))
    args = parser.parse_args()
    results: dict[str, dict[tuple[str, int], dict]] = {run: {} for run in args.runs}
    with tempfile.TemporaryDirectory() as tmp:
        for world in args.worlds:
            config = SimConfig.from_dict(SETUPS.get(world, {}), source=f"{world} setup")
            config.world = load_world(builtin_world_path(world))
            for seed in args.seeds:
                log = Path(tmp) / f"{world}-{seed}.mcap"
                write_session(log, simulate(config, seed=seed))
                for run in args.runs:
                    m = measure(log, run)
                    results[run][(world, seed)] = m
                    print(f"\n{world} seed {seed} {run}: {summary(m)}", flush=True)
                    print("   " + ", ".join(
                        f"{n} {e:+.3f}±{sd:.3f} {u}" + ("" if d else " (not determined)")
                        for n, e, sd, u, d in m["rows"]), flush=True)  # fmt: skip
    for run in args.runs:
        ms = list(results[run].values())
        z = np.array([abs(e) / sd for m in ms for _, e, sd, _, d in m["rows"]
                      if d and sd > 0])  # fmt: skip
        gaps = [m["gap"] / abs(m["truth_value"]) for m in ms]
        wheel = max(abs(e) for m in ms for _, e, _, u, _ in m["rows"] if u == "%")
        xy = max(abs(e) for m in ms for _, e, _, u, _ in m["rows"] if u == "mm")
        print(f"\n{run} over {len(ms)} sessions: worst wheel error {wheel:.3f} %, laser x/y "
              f"{xy:.2f} mm; optimality gap min {100 * min(gaps):+.3f} % of the truth's value; "
              f"errors within 1x their ± {np.mean(z <= 1):.1%}, within 2x {np.mean(z <= 2):.1%}, "
              f"median error / ± {np.median(z):.2f} ({z.size} determined parameters); median wall "
              f"{np.median([m['wall'] for m in ms]):.1f} s")  # fmt: skip
        for world in args.worlds:
            seeds = sorted(s for w, s in results[run] if w == world)
            rows = [r for s in seeds for r in results[run][(world, s)]["rows"]]
            zw = np.array([abs(e) / sd for _, e, sd, _, d in rows if d and sd > 0])
            print(f"{run} {world} over {len(seeds)} seeds: worst wheel error "
                  f"{max(abs(e) for _, e, _, u, _ in rows if u == '%'):.3f} %, laser x/y "
                  f"{max(abs(e) for _, e, _, u, _ in rows if u == 'mm'):.2f} mm, time offset "
                  f"{max((abs(e) for _, e, _, u, _ in rows if u == 'ms'), default=0.0):.1f} ms; "
                  f"errors within 2x their ± {np.mean(zw <= 2):.1%} of {zw.size}")  # fmt: skip
            if len(seeds) >= 2:
                a = _flat(results[run][(world, seeds[0])]["result"])
                b = _flat(results[run][(world, seeds[1])]["result"])
                s = {k: consistency(a[k], b[k]) for k in a}
                k = max(s, key=s.__getitem__)
                print(f"{run} {world}: S(i) between seeds {seeds[0]} and {seeds[1]}: max "
                      f"{100 * s[k]:.3f} % ({k})")


def _flat(result: Calibration) -> dict[str, float]:
    """The optimised parameters by name (B is 1 / l, not one of them)."""
    return {n: v for n, v in result.flat().items() if not n.endswith(".separation")}


if __name__ == "__main__":
    main()
