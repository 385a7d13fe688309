"""Two long real drives of one robot: do their calibrations agree, and beat the nominal?

The BreezySLAM Mines rover logs exp1.dat and exp2.dat (the same robot on the same floor,
44 m drives with few turns and no turns on the spot) are calibrated with the shipped
rover config (floorcal/data/breezyslam_rover.yaml: bounds and nominal values only) and a
preset. Printed per log: the objective the calibration chose and why, what it found of
the laser's time offset, the warnings about peaks and the nominal, then every
parameter with its spread (±) and whether the log determines it, and the map's quality
at the nominal and at the calibrated parameters by the objective optimised and by the
paper's I(m), on the same scans; then, for every parameter both logs determine, whether
the two agree within their spreads: |p1 - p2| <= 2 sqrt(s1^2 + s2^2).

Two experiments on the scans' timing (the encoders and the scan share a text line and
its stamp, but a URG-04LX sweeps its 682 beams over 67 ms of a 100 ms turn):
--scan-offset S stamps every scan S seconds after its line (negative: before), and
--sectors K splits each scan into K sectors of consecutive beams, each stamped at its
middle beam's time (1024 steps per 100 ms turn, the middle beam at the scan's stamp), so
the robot's motion during the sweep is followed; the scan minima (search_scans,
refine_scans) are multiplied by K so the same beams are used. Scans a shift moves
outside the wheel data's span are dropped by the calibration.

The logs are not part of the project: give their folder with --data or
FLOORCAL_BREEZYSLAM_DATA.
Run: python benchmarks/bench_real_drives.py --data DIR [--preset default] [--set KEY=VALUE]
     [--scan-offset S] [--sectors K] [--config ROBOT.yaml]
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import CalibrationResult, Calibrator
from floorcal.log.breezyslam import SCAN_TIME, STEPS_PER_TURN, read_breezyslam, rover_config_path
from floorcal.log.session import Session

LOGS = ("exp1", "exp2")
STEP_TIME = SCAN_TIME / STEPS_PER_TURN  # s per URG step: 1024 steps per 100 ms turn


def retimed(session: Session, offset: float, sectors: int) -> Session:
    """``session`` with every scan ``offset`` s later and split into ``sectors`` sectors,
    each stamped at its middle beam's time (the scan's middle beam at the scan's stamp)."""
    laser = session.lasers["laser"]
    if sectors == 1:
        return replace(session, lasers={"laser": replace(laser, stamps=laser.stamps + offset)})
    beams = laser.beam_count
    edges = np.linspace(0, beams, sectors + 1).round().astype(int)
    stamps, ranges = [], []
    for lo, hi in itertools.pairwise(edges):
        part = np.full_like(laser.ranges, np.nan)
        part[:, lo:hi] = laser.ranges[:, lo:hi]
        middle = 0.5 * (lo + hi - 1) - 0.5 * (beams - 1)  # beams from the scan's middle
        stamps.append(laser.stamps + offset + middle * STEP_TIME)
        ranges.append(part)
    split = replace(laser, stamps=np.concatenate(stamps), ranges=np.concatenate(ranges))
    return replace(session, lasers={"laser": split})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("FLOORCAL_BREEZYSLAM_DATA"),
                        help="folder holding exp1.dat and exp2.dat")  # fmt: skip
    parser.add_argument("--preset", default="default")
    parser.add_argument("--config", default=None, metavar="ROBOT.yaml",
                        help="robot config (default: the shipped rover config)")  # fmt: skip
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--scan-offset", type=float, default=0.0, metavar="S",
                        help="stamp each scan S seconds after its line's stamp")  # fmt: skip
    parser.add_argument("--sectors", type=int, default=1, metavar="K",
                        help="split each scan into K sectors timed by their beams")  # fmt: skip
    args = parser.parse_args()
    if args.sectors < 1:
        parser.error("--sectors must be 1 or more")
    if not args.data or not all((Path(args.data) / f"{n}.dat").is_file() for n in LOGS):
        parser.error("give the folder of exp1.dat and exp2.dat with --data")
    overrides = {k: yaml.safe_load(v) for k, _, v in (s.partition("=") for s in args.set)}
    config = load_robot_config(args.config or rover_config_path())
    settings = settings_for(args.preset, config, overrides)
    if args.sectors > 1:  # the minima count scans: keep the same beams
        settings = replace(settings, search_scans=settings.search_scans * args.sectors,
                           refine_scans=settings.refine_scans * args.sectors)  # fmt: skip
    print(f"scans stamped {args.scan_offset:+g} s from their lines, {args.sectors} sector(s)")
    results: dict[str, CalibrationResult] = {}
    for name in LOGS:
        session = retimed(read_breezyslam(Path(args.data) / f"{name}.dat"), args.scan_offset,
                          args.sectors)  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            result = Calibrator(config, settings).fit(session)
        results[name] = result
        print(f"\n{name}: {time.perf_counter() - t0:.1f} s, {result.evaluations} evaluations, "
              f"{result.settings.restarts} restart(s)")
        choice = result.checks.get("objective_choice", {})
        print(f"   objective: {choice.get('reason', result.settings.objective)}")
        for scan in result.time_offset_scans:
            print(f"   {scan.describe()}")
        for text in result.warnings:
            if "more than one peak" in text or "below the nominal" in text:
                print(f"   warning: {text}")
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
