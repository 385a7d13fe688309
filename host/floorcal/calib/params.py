"""The optimiser's parameter vector, and the true parameters of a simulated log.

:class:`ParameterLayout` is the one place that knows how the parameters sit in
a vector: per floor (Rl, Rr, l), then per laser (x, y, yaw), then the time
offsets of the lasers that calibrate one. The shapes themselves
(:class:`~floorcal.robot.calibration.Calibration` and its parts) are
:mod:`floorcal.robot.calibration`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from floorcal.log.session import Session
from floorcal.robot.calibration import (
    LASER_KEYS,
    TIME_OFFSET,
    WHEEL_KEYS,
    Calibration,
    LaserPose,
    WheelParams,
)


def truth_of(session: Session) -> Calibration | None:
    """The true parameters of a simulated log (``floorcal.truth``); None for a recorded one."""
    if session.truth is None:
        return None
    return Calibration.from_dict(session.truth, f"floorcal.truth of {session.source}")


@dataclass(frozen=True)
class ParameterLayout:
    """Where each parameter sits in a vector: per floor (Rl, Rr, l), then per laser (x, y,
    yaw), then the time offset of each laser of ``timed`` (the others' is 0).

    The vector methods take one vector (D,) or a batch (..., D).
    """

    floors: tuple[str, ...]
    lasers: tuple[str, ...]
    timed: tuple[str, ...] = field(default=(), kw_only=True)  # lasers with a time offset

    @property
    def size(self) -> int:
        return self.time_slice.stop

    @property
    def names(self) -> list[str]:
        return ([f"{f}.{k}" for f in self.floors for k in WHEEL_KEYS]
                + [f"{j}.{k}" for j in self.lasers for k in LASER_KEYS]
                + [f"{j}.{TIME_OFFSET}" for j in self.timed])  # fmt: skip

    @property
    def wheel_slice(self) -> slice:
        return slice(0, len(WHEEL_KEYS) * len(self.floors))

    @property
    def laser_slice(self) -> slice:
        start = self.wheel_slice.stop
        return slice(start, start + len(LASER_KEYS) * len(self.lasers))

    @property
    def time_slice(self) -> slice:
        start = self.laser_slice.stop
        return slice(start, start + len(self.timed))

    def time_offsets(self, x: np.ndarray) -> np.ndarray:
        """(..., L): every laser's time offset (0 for a laser not in ``timed``)."""
        x = np.asarray(x)
        out = np.zeros((*x.shape[:-1], len(self.lasers)))
        for k, j in enumerate(self.timed):
            out[..., self.lasers.index(j)] = x[..., self.time_slice.start + k]
        return out

    def laser_rows(self, x: np.ndarray) -> np.ndarray:
        """(..., L, 4): rows (x, y, yaw, time offset), one per laser."""
        return np.concatenate([self.laser_params(x), self.time_offsets(x)[..., None]], axis=-1)

    def wheel_params(self, x: np.ndarray) -> np.ndarray:
        """(..., F, 3): rows (Rl, Rr, l), one per floor."""
        x = np.asarray(x)
        return x[..., self.wheel_slice].reshape(*x.shape[:-1], len(self.floors), len(WHEEL_KEYS))

    def laser_params(self, x: np.ndarray) -> np.ndarray:
        """(..., L, 3): rows (x, y, yaw), one per laser."""
        x = np.asarray(x)
        return x[..., self.laser_slice].reshape(*x.shape[:-1], len(self.lasers), len(LASER_KEYS))

    def join(self, wheels: Any, lasers: Any, time_offsets: Any = ()) -> np.ndarray:
        """The vector of (F, 3) wheel rows, (L, 3) laser rows and the time offsets of the
        ``timed`` lasers, in their order."""
        wheels = np.asarray(wheels, dtype=np.float64).reshape(len(self.floors), len(WHEEL_KEYS))
        lasers = np.asarray(lasers, dtype=np.float64).reshape(len(self.lasers), len(LASER_KEYS))
        times = np.asarray(time_offsets, dtype=np.float64).reshape(len(self.timed))
        return np.concatenate([wheels.ravel(), lasers.ravel(), times])

    def calibration(self, x: np.ndarray, source: str = "in memory") -> Calibration:
        floors = {f: WheelParams(*map(float, row))
                  for f, row in zip(self.floors, self.wheel_params(x), strict=True)}  # fmt: skip
        lasers = {j: LaserPose(*map(float, row))
                  for j, row in zip(self.lasers, self.laser_rows(x), strict=True)}  # fmt: skip
        return Calibration(floors, lasers, source)

    def vector(self, calibration: Calibration) -> np.ndarray:
        """The vector of ``calibration``'s values for this layout's floors and lasers."""
        return self.join(
            [calibration.wheels_for(f).values() for f in self.floors],
            [calibration.pose_of(j).values() for j in self.lasers],
            [calibration.pose_of(j).time_offset for j in self.timed],
        )

    def from_dict(self, data: Any, source: str) -> np.ndarray:
        """The vector of a calibration.json-shaped mapping (e.g. a truth); ``source`` names it."""
        return self.vector(Calibration.from_dict(data, source))
