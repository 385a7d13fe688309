"""Odometry per floor: compiled integration against the plain equations and geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from floorcal.calib.geometry import beam_end, laser_frame
from floorcal.robot.integrator import integrate, integrate_at
from floorcal.robot.kinematics import integrate_reference

PARAMS = np.array([[0.0945, 0.0960, 2.79], [0.0962, 0.0973, 2.80]])


def test_compiled_matches_reference_on_random_motion() -> None:
    rng = np.random.default_rng(0)
    dphi = rng.normal(0.02, 0.03, (5000, 2))
    dphi[::97] *= 20  # a few large increments take the exact sin/cos path
    floors = (np.arange(5000) // 700) % 2
    got = integrate(dphi, floors, PARAMS)
    p = PARAMS[floors]
    ref = np.c_[integrate_reference(dphi[:, 0], dphi[:, 1], p[:, 0], p[:, 1], p[:, 2])]
    np.testing.assert_allclose(got, ref, atol=1e-10, rtol=0)


def test_straight_line_and_spin_in_place() -> None:
    n = 100
    straight = np.full((n, 2), 0.1)
    params = np.array([[0.1, 0.1, 1 / 0.4]])
    poses = integrate(straight, np.zeros(n, int), params)
    assert poses[-1] == pytest.approx([n * 0.01, 0.0, 0.0])
    spin = np.tile([-0.1, 0.1], (n, 1))
    poses = integrate(spin, np.zeros(n, int), params)
    # Each interval turns 2 * 0.01 / 0.4 rad; the position stays put.
    assert poses[-1, :2] == pytest.approx([0.0, 0.0], abs=1e-15)
    assert poses[-1, 2] == pytest.approx(n * 0.02 / 0.4)


def test_arc_follows_a_circle() -> None:
    # Right wheel faster: a left turn on a circle of radius R about (0, R).
    b, r = 0.35, 0.095
    radius = 0.8
    steps = 2000
    w = 0.5 / steps  # rad of robot heading per step
    dl, dr = (radius - b / 2) * w / r, (radius + b / 2) * w / r
    dphi = np.tile([dl, dr], (steps, 1))
    poses = integrate(dphi, np.zeros(steps, int), np.array([[r, r, 1 / b]]))
    x, y, th = poses[-1]
    assert th == pytest.approx(0.5)
    # The midpoint rule places each step on the chord: close to the true arc.
    assert math.hypot(x, y - radius) == pytest.approx(radius, rel=1e-6)


def test_integrate_at_selected_samples_only() -> None:
    rng = np.random.default_rng(1)
    dphi = rng.normal(0.02, 0.01, (300, 2))
    floors = np.zeros(300, dtype=np.int64)
    wanted = np.array([0, 0, 5, 150, 300], dtype=np.int64)
    out = np.empty((5, 3))
    integrate_at(dphi, floors, PARAMS[:1], wanted, out)
    full = integrate(dphi, floors, PARAMS[:1])
    np.testing.assert_allclose(out, full[wanted], atol=1e-12)


def _pose_matrix(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def test_laser_frame_and_beam_end_compose_the_poses() -> None:
    robot, laser = (1.5, -2.0, 0.7), (0.07, -0.135, -0.795)
    ox, oy, c, s = laser_frame(*robot, *laser)
    world = _pose_matrix(*robot) @ _pose_matrix(*laser)
    assert (ox, oy) == pytest.approx((world[0, 2], world[1, 2]), abs=1e-15)
    assert (c, s) == pytest.approx((world[0, 0], world[1, 0]), abs=1e-15)
    bearings = np.linspace(-2.0, 2.0, 7)
    r = np.linspace(0.1, 4.0, 7)
    ex, ey = beam_end(ox, oy, c, s, r, np.cos(bearings), np.sin(bearings))
    points = world @ np.stack([r * np.cos(bearings), r * np.sin(bearings), np.ones(7)])
    np.testing.assert_allclose(ex, points[0], atol=1e-14)
    np.testing.assert_allclose(ey, points[1], atol=1e-14)
    # With the body at the origin: the laser in the robot frame, exactly.
    assert laser_frame(0.0, 0.0, 0.0, *laser) == (
        laser[0], laser[1], math.cos(laser[2]), math.sin(laser[2])
    )
