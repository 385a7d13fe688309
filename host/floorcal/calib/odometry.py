"""Differential-drive odometry per floor region (the paper's eqs 3-5), compiled.

For interval i with wheel rotations dphi_l, dphi_r (rad) on floor f:

    dL  = (dphi_r * Rr + dphi_l * Rl) / 2
    dth = (dphi_r * Rr - dphi_l * Rl) * l
    x  += dL * cos(th + dth / 2);  y += dL * sin(th + dth / 2);  th += dth

The heading is carried as a unit vector and rotated by dth/2 twice per
interval, with sin/cos of the small half-angle from a series where that is
exact to rounding; so a 350 s log at 50 Hz costs no trig call per interval.
"""

from __future__ import annotations

import math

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


@nb.njit(cache=True)
def integrate_at(dphi, floor_of_interval, wheel_params, wanted, out) -> None:
    """Poses after interval ``wanted[k] - 1`` (i.e. at wheel sample ``wanted[k]``).

    ``dphi`` (N, 2) left/right increments, ``floor_of_interval`` (N,) int,
    ``wheel_params`` (F, 3) rows (Rl, Rr, l), ``wanted`` sorted sample indices
    in [0, N]; ``out`` (len(wanted), 3) receives (x, y, th). Starts at (0, 0, 0).
    """
    x = 0.0
    y = 0.0
    th = 0.0
    c = 1.0
    s = 0.0
    k = 0
    n_wanted = wanted.shape[0]
    while k < n_wanted and wanted[k] == 0:
        out[k, 0] = 0.0
        out[k, 1] = 0.0
        out[k, 2] = 0.0
        k += 1
    for i in range(dphi.shape[0]):
        if k >= n_wanted:
            return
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


def integrate_reference(
    dphi: np.ndarray, floor_of_interval: np.ndarray, wheel_params: np.ndarray
) -> np.ndarray:
    """The same equations written out plainly with numpy (for tests)."""
    p = np.asarray(wheel_params, dtype=np.float64).reshape(-1, 3)[floor_of_interval]
    left = dphi[:, 0] * p[:, 0]
    right = dphi[:, 1] * p[:, 1]
    dl = 0.5 * (right + left)
    dth = (right - left) * p[:, 2]
    th = np.concatenate([[0.0], np.cumsum(dth)])
    mid = th[:-1] + 0.5 * dth
    x = np.concatenate([[0.0], np.cumsum(dl * np.cos(mid))])
    y = np.concatenate([[0.0], np.cumsum(dl * np.sin(mid))])
    return np.c_[x, y, th]
