"""The compiled differential-drive integrator (eqs 3-5, :mod:`floorcal.robot.kinematics`).

:func:`integrate_from` is the one integrator that the calibration's maps, the
floor-aware odometry and the reports use. The heading is carried as a unit vector
and rotated by dth/2 twice per interval, with sin/cos of the small half-angle from a
series where that is exact to rounding; so a 350 s log at 50 Hz costs no trig call
per interval. The tests hold it to :func:`floorcal.robot.kinematics.integrate_reference`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np

# |half-angle| below this: 5-term series are exact to double rounding.
_SERIES_LIMIT = 0.02


@nb.njit(cache=True, inline="always")
def _half_turn(h: float) -> tuple[float, float]:
    if abs(h) < _SERIES_LIMIT:
        h2 = h * h
        c = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0)))
        s = h * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0))))
        return c, s
    return math.cos(h), math.sin(h)


STATE_SIZE = 5
"""An integration state: x, y, th, and the heading's unit vector (cos th, sin th)."""


def start_state(pose: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The state at ``pose`` (x, y, yaw): where an integration starts."""
    x, y, yaw = (float(v) for v in pose)
    return np.array([x, y, yaw, math.cos(yaw), math.sin(yaw)])


@nb.njit(cache=True, inline="always")
def integrate_from(state, dphi, floor_of_interval, wheel_params, wanted, out) -> None:
    """Continue the integration in ``state`` over ``dphi``: poses after interval
    ``wanted[k] - 1`` (i.e. at sample ``wanted[k]`` counted from the state's sample 0).

    ``state`` (STATE_SIZE,) is updated in place to the end of the last interval
    integrated (all of them unless ``wanted`` ends earlier), so a stream of
    increments fed in pieces gives the same poses as one call over all of them.
    ``dphi`` (N, 2) left/right increments, ``floor_of_interval`` (N,) int,
    ``wheel_params`` (F, 3) rows (Rl, Rr, l), ``wanted`` sorted sample indices in
    [0, N]; ``out`` (len(wanted), 3) receives (x, y, th).
    """
    x = state[0]
    y = state[1]
    th = state[2]
    c = state[3]
    s = state[4]
    k = 0
    n_wanted = wanted.shape[0]
    while k < n_wanted and wanted[k] == 0:
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = th
        k += 1
    for i in range(dphi.shape[0]):
        if k >= n_wanted:
            break
        f = floor_of_interval[i]
        left = dphi[i, 0] * wheel_params[f, 0]
        right = dphi[i, 1] * wheel_params[f, 1]
        dl = 0.5 * (right + left)
        dth = (right - left) * wheel_params[f, 2]
        hc, hs = _half_turn(0.5 * dth)
        # Heading at mid-interval, then at the end of the interval.
        mc = c * hc - s * hs
        ms = s * hc + c * hs
        x += dl * mc
        y += dl * ms
        c = mc * hc - ms * hs
        s = ms * hc + mc * hs
        th += dth
        while k < n_wanted and wanted[k] == i + 1:
            out[k, 0] = x
            out[k, 1] = y
            out[k, 2] = th
            k += 1
    state[0] = x
    state[1] = y
    state[2] = th
    state[3] = c
    state[4] = s


@nb.njit(cache=True)
def integrate_at(dphi, floor_of_interval, wheel_params, wanted, out) -> None:
    """Poses after interval ``wanted[k] - 1`` (i.e. at wheel sample ``wanted[k]``),
    starting at (0, 0, 0); arguments as :func:`integrate_from`."""
    state = np.empty(STATE_SIZE)
    state[0] = 0.0
    state[1] = 0.0
    state[2] = 0.0
    state[3] = 1.0
    state[4] = 0.0
    integrate_from(state, dphi, floor_of_interval, wheel_params, wanted, out)


def integrate(
    dphi: np.ndarray, floor_of_interval: np.ndarray, wheel_params: np.ndarray
) -> np.ndarray:
    """Poses (N + 1, 3) at every wheel sample, starting at the origin."""
    n = dphi.shape[0]
    out = np.empty((n + 1, 3))
    integrate_at(
        np.ascontiguousarray(dphi, dtype=np.float64),
        np.ascontiguousarray(floor_of_interval, dtype=np.int64),
        np.ascontiguousarray(wheel_params, dtype=np.float64).reshape(-1, 3),
        np.arange(n + 1, dtype=np.int64),
        out,
    )
    return out


def body_increments(
    dphi: np.ndarray, floor_of_interval: np.ndarray, wheel_params: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Travel dL (m) and heading change dth (rad) of every interval (eqs 3-4), (N,) each."""
    p = np.asarray(wheel_params, dtype=np.float64).reshape(-1, 3)[floor_of_interval]
    left = dphi[:, 0] * p[:, 0]
    right = dphi[:, 1] * p[:, 1]
    return 0.5 * (right + left), (right - left) * p[:, 2]
