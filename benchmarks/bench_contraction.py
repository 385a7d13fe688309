"""The contraction bias: which objective prefers a shrunken odometry on a long drive?

Along the translation-scale line through the nominal parameters (both wheel radii
times k, the wheel separation times k: the same turns, k times the travel), print the
three objectives on the two BreezySLAM rover logs (44 m drives beside long walls):
crispness and thinness on the default preset's refinement scans (windows of 5 rad of
turning), and the paper's I(m) of the reported map (every 5th scan, every beam). An
objective that rises as k falls below 1 rewards scans that overlap more, not scans
that agree. The laser pose and time offset are the config's nominal values
(no offset): only the scale moves.

The logs are not part of the project: give their folder with --data or
FLOORCAL_BREEZYSLAM_DATA.
Run: python benchmarks/bench_contraction.py --data DIR [--scales 0.90 0.95 ...]
"""

from __future__ import annotations

import argparse
import os
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.crispness import CrispnessObjective
from floorcal.calib.engine import Calibrator, report_problem
from floorcal.calib.objective import MapObjective
from floorcal.calib.thinness import ThinnessObjective
from floorcal.log.breezyslam import read_breezyslam, rover_config_path

LOGS = ("exp1", "exp2")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("FLOORCAL_BREEZYSLAM_DATA"),
                        help="folder holding exp1.dat and exp2.dat")  # fmt: skip
    parser.add_argument("--scales", type=float, nargs="+",
                        default=[0.90, 0.92, 0.94, 0.96, 0.98, 1.00, 1.02, 1.04])  # fmt: skip
    args = parser.parse_args()
    if not args.data or not all((Path(args.data) / f"{n}.dat").is_file() for n in LOGS):
        parser.error("give the folder of exp1.dat and exp2.dat with --data")
    config = load_robot_config(rover_config_path())
    settings = settings_for("default", config, {"objective": "crispness"})
    for name in LOGS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the observability note: not under test here
            problem = Calibrator(config, settings).prepare(read_breezyslam(Path(args.data)
                                                                           / f"{name}.dat"))
        refine = problem.refinement()
        crisp = CrispnessObjective(refine)
        thin = ThinnessObjective(replace(refine, settings=replace(refine.settings,
                                                                  objective="thinness")))
        information = MapObjective(report_problem(problem))
        nominal = problem.space.nominal_point
        points = []
        for k in args.scales:
            x = nominal.copy()
            x[:2] *= k  # Rl, Rr
            x[2] /= k  # l = 1/B
            points.append(x)
        xs = np.array(points)
        c, t = crisp(xs), thin(xs)
        m = [information.information(x) for x in xs]
        print(f"\n{name}: along the translation scale k through the nominal parameters")
        print(f"   {'k':>5s}  {'crispness':>9s}  {'thinness':>9s}  {'I(m)':>7s}")
        for k, ci, ti, mi in zip(args.scales, c, t, m, strict=True):
            print(f"   {k:5.2f}  {ci:9.4f}  {ti:9.3f}  {mi:7.4f}")
        best = {n: args.scales[int(np.argmax(v))] for n, v in
                (("crispness", c), ("thinness", t), ("I(m)", m))}  # fmt: skip
        print("   highest at k = " + ", ".join(f"{v:.2f} ({n})" for n, v in best.items()))


if __name__ == "__main__":
    main()
