"""Differential-drive kinematics per floor region (the paper's eqs 3-5), in numpy.

For interval i with wheel rotations dphi_l, dphi_r (rad) on floor f:

    dL  = (dphi_r * Rr + dphi_l * Rl) / 2
    dth = (dphi_r * Rr - dphi_l * Rl) * l
    x  += dL * cos(th + dth / 2);  y += dL * sin(th + dth / 2);  th += dth

:func:`integrate_reference` states the equations plainly: the simulator drives with
it, and the tests hold the compiled integrator (:mod:`floorcal.robot.integrator`) to
it. :func:`wheel_increments` is their inverse; :func:`interval_floors` says which
floor each wheel interval is on. No numba here: the simulator and the command line's
start-up import this module.
"""

from __future__ import annotations

import numpy as np


def integrate_reference(
    dphi_left: np.ndarray,
    dphi_right: np.ndarray,
    left_radius: np.ndarray | float,
    right_radius: np.ndarray | float,
    inv_separation: np.ndarray | float,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs 3-5 written out plainly with numpy: poses (x, y, th), one per step + 1; the
    parameters a scalar or one per step."""
    d_length = (dphi_right * right_radius + dphi_left * left_radius) / 2.0
    d_theta = (dphi_right * right_radius - dphi_left * left_radius) * inv_separation
    x0, y0, th0 = start
    theta = th0 + np.concatenate([[0.0], np.cumsum(d_theta)])
    heading = theta[:-1] + d_theta / 2.0
    x = x0 + np.concatenate([[0.0], np.cumsum(d_length * np.cos(heading))])
    y = y0 + np.concatenate([[0.0], np.cumsum(d_length * np.sin(heading))])
    return x, y, theta


def wheel_increments(
    v: np.ndarray,
    w: np.ndarray,
    dt: float,
    left_radius: np.ndarray | float,
    right_radius: np.ndarray | float,
    inv_separation: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Wheel rotations (rad) per step that make body speeds v (m/s), w (rad/s).

    Inverse of eqs 3-4: dL = v dt, dth = w dt.
    """
    half_turn = w * dt / (2.0 * inv_separation)  # (dth / l) / 2
    dphi_left = (v * dt - half_turn) / left_radius
    dphi_right = (v * dt + half_turn) / right_radius
    return dphi_left, dphi_right


def interval_floors(decision_t: np.ndarray, codes: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """The floor code of every wheel interval (between ``stamps[i]`` and ``stamps[i + 1]``):
    that of the last decision at or before the interval's start, or of the first decision
    for intervals before any (``decision_t`` sorted)."""
    idx = np.searchsorted(decision_t, stamps[:-1], side="right") - 1
    return codes[np.clip(idx, 0, None)]
