"""Does the drive excite every parameter? A check per floor region before optimising.

Straight runs alone leave the wheel separation free, turns on the spot alone
leave the translation scale free, and arcs tie the two together, so the
trajectory must mix straight lines, turns on the spot and arcs. Each floor
needs some seconds of each; the motion is classified on short windows of the
nominal odometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floorcal.robot.integrator import body_increments

WINDOW_S = 1.0  # s of motion per classified window
MIN_SECONDS = 3.0  # of each kind per floor
MOVING_V = 0.01  # m/s: slower is "not translating"
TURNING_W = 0.05  # rad/s: slower is "not turning"


@dataclass
class MotionSummary:
    floor: str
    straight_s: float
    spin_s: float
    arc_s: float

    def missing(self) -> list[str]:
        kinds = (("straight runs", self.straight_s), ("turns on the spot", self.spin_s),
                 ("arcs", self.arc_s))  # fmt: skip
        return [name for name, seconds in kinds if seconds < MIN_SECONDS]


def summarise_motion(
    stamps: np.ndarray,
    dphi: np.ndarray,
    floor_of_interval: np.ndarray,
    floors: tuple[str, ...],
    wheel_params: np.ndarray,
) -> list[MotionSummary]:
    """Seconds of straight, spin and arc motion on each floor (nominal parameters)."""
    dl, dth = body_increments(dphi, floor_of_interval, wheel_params)
    t = stamps[:-1] - stamps[0]
    window = np.floor(t / WINDOW_S).astype(np.int64)
    out = []
    for f, name in enumerate(floors):
        on = floor_of_interval == f
        if not on.any():
            out.append(MotionSummary(name, 0.0, 0.0, 0.0))
            continue
        w = window[on]
        dt = np.diff(stamps)[on]
        span = np.bincount(w, weights=dt)
        keep = span > 0.5 * WINDOW_S
        v = np.abs(np.bincount(w, weights=dl[on]))[keep] / span[keep]
        om = np.abs(np.bincount(w, weights=dth[on]))[keep] / span[keep]
        secs = span[keep]
        moving = v > MOVING_V
        turning = om > TURNING_W
        # Arcs: turning while translating, with a turn radius that is not tiny.
        arc = moving & turning & (v / np.maximum(om, 1e-9) > 0.1)
        out.append(
            MotionSummary(
                name,
                straight_s=float(secs[moving & ~turning].sum()),
                spin_s=float(secs[~moving & turning].sum()),
                arc_s=float(secs[arc].sum()),
            )
        )
    return out
