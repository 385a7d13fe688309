"""How the default calibration's cost grows with the drive: wall time and accuracy.

The same room driven 90, 175, 350, 700 and 1,400 s (`floorcal simulate --duration S`,
the paper-like two-floor two-laser robot, one seed): for each, the fit's wall time and
its stages, the worst wheel error (%) and laser x/y error (mm) against the simulator's
truth, and how many of the errors lie within their reported ± (1x, 2x).

The stages see a bounded number of scans (the search 80-160 a laser, the refinement
350-700), so past 700 s a longer drive costs more only in reading it, in the wheel
samples every evaluation integrates and in the reported map (every 5th scan).
Target (issue: the default calibration in 20 seconds): the 1,400 s session at most 2x
the 350 s one, at no loss of accuracy.
Run: python benchmarks/bench_scaling.py [--durations 90 175 350 700 1400] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

# The sibling benchmark's measurement (`python benchmarks/...` puts benchmarks/ on the path).
from bench_calibration import measure
from floorcal.log.mcap_io import write_session
from floorcal.sim.simulate import SimConfig, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[90, 175, 350, 700, 1400])
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for duration in args.durations:
            config = SimConfig.default()
            config.duration = duration
            log = Path(tmp) / f"drive-{duration:g}.mcap"
            write_session(log, simulate(config, seed=args.seed))
            m = measure(log, "default")
            rows = m["rows"]
            wheel = max(abs(e) for _, e, _, u, _ in rows if u == "%")
            xy = max(abs(e) for _, e, _, u, _ in rows if u == "mm")
            z = np.array([abs(e) / sd for _, e, sd, _, d in rows if d and sd > 0])
            stages = ", ".join(f"{k} {v:.1f}" for k, v in m["seconds"].items())
            walls[duration] = m["wall"]
            print(f"{duration:6g} s drive: fit {m['wall']:6.1f} s ({stages}); worst error "
                  f"{wheel:.3f} % wheels, {xy:.2f} mm laser x/y; within 1x/2x of ± "
                  f"{np.mean(z <= 1):.0%}/{np.mean(z <= 2):.0%} of {z.size}", flush=True)
    if 350 in walls and 1400 in walls:
        print(f"1400 s / 350 s: {walls[1400] / walls[350]:.2f}x (target at most 2x)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
