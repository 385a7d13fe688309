"""Two long real drives of one robot: do their calibrations agree, and beat the nominal?

The BreezySLAM Mines rover logs exp1.dat and exp2.dat (the same robot on the same floor,
44 m drives with few turns and no turns on the spot) are calibrated with the shipped
rover config (floorcal/data/breezyslam_rover.yaml) and a preset. Printed per log: every
parameter with its spread (±) and whether the log determines it, and the map's quality
at the nominal and at the calibrated parameters by the objective optimised and by the
paper's I(m), on the same scans; then, for every parameter both logs determine, whether
the two agree within their spreads: |p1 - p2| <= 2 sqrt(s1^2 + s2^2).

The logs are not part of the project: give their folder with --data or
FLOORCAL_BREEZYSLAM_DATA.
Run: python benchmarks/bench_real_drives.py --data DIR [--preset default] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings
from pathlib import Path

import yaml

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import CalibrationResult, Calibrator
from floorcal.log.breezyslam import read_breezyslam, rover_config_path

LOGS = ("exp1", "exp2")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("FLOORCAL_BREEZYSLAM_DATA"),
                        help="folder holding exp1.dat and exp2.dat")  # fmt: skip
    parser.add_argument("--preset", default="default")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if not args.data or not all((Path(args.data) / f"{n}.dat").is_file() for n in LOGS):
        parser.error("give the folder of exp1.dat and exp2.dat with --data")
    overrides = {k: yaml.safe_load(v) for k, _, v in (s.partition("=") for s in args.set)}
    config = load_robot_config(rover_config_path())
    settings = settings_for(args.preset, config, overrides)
    results: dict[str, CalibrationResult] = {}
    for name in LOGS:
        session = read_breezyslam(Path(args.data) / f"{name}.dat")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            result = Calibrator(config, settings).fit(session)
        results[name] = result
        print(f"\n{name}: {time.perf_counter() - t0:.1f} s, {result.evaluations} evaluations")
        print(f"   {result.settings.objective}: nominal {result.nominal_objective_value:.5g} "
              f"-> calibrated {result.objective_value:.5g}; I(m) of every 5th scan: nominal "
              f"{result.nominal_map_information:.4f} -> calibrated "
              f"{result.map_information:.4f}")  # fmt: skip
        for k, pname in enumerate(result.problem.space.names):
            d = result.determination[pname]
            note = "" if d.determined else "  NOT DETERMINED"
            note += " (at a bound)" if d.at_bound else ""
            print(f"   {pname:24s} {result.x[k]:.6g} ± {result.spread[k]:.2g}{note}")
    a, b = (results[n] for n in LOGS)
    print("\nagreement of the parameters both determine, |p1 - p2| / (2 sqrt(s1^2 + s2^2)):")
    worst = 0.0
    for k, pname in enumerate(a.problem.space.names):
        both = a.determination[pname].determined and b.determination[pname].determined
        ratio = abs(a.x[k] - b.x[k]) / (2 * math.hypot(a.spread[k], b.spread[k]))
        if both:
            worst = max(worst, ratio)
        print(f"   {pname:24s} {ratio:.2f}" + ("" if both else "  (not compared)"))
    beats = all(
        r.objective_value >= r.nominal_objective_value
        and r.map_information >= r.nominal_map_information
        for r in results.values()
    )
    print(f"worst agreement ratio {worst:.2f} (<= 1 agrees); both beat the nominal on both "
          f"figures: {beats}")


if __name__ == "__main__":
    main()
