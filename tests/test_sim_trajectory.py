"""Drive planning, rendering and the odometry equations."""

from __future__ import annotations

import numpy as np
import pytest

from floorcal.robot.calibration import WheelParams
from floorcal.robot.kinematics import integrate_reference, wheel_increments
from floorcal.sim.trajectory import (
    KIND_CODE,
    Plan,
    PlanningError,
    Primitive,
    TrajectoryConfig,
    TruePath,
    plan_trajectory,
    primitive_points,
    render_path,
)
from floorcal.sim.world import World, default_world, world_from_dict

DURATION = 350.0
DT = 0.001
CARPET = WheelParams(0.0945349, 0.0960021, 2.79122)


@pytest.fixture(scope="module")
def world() -> World:
    return default_world()


@pytest.fixture(scope="module")
def paths(world: World) -> dict[int, tuple[Plan, TruePath]]:
    config = TrajectoryConfig()
    out = {}
    for seed in range(4):
        plan = plan_trajectory(world, config, DURATION, np.random.default_rng(seed))
        out[seed] = (plan, render_path(plan, world, DURATION, DT))
    return out


def test_wheel_increments_invert_the_odometry_equations() -> None:
    rng = np.random.default_rng(0)
    v = rng.uniform(-0.1, 0.1, 5000)
    w = rng.uniform(-0.5, 0.5, 5000)
    dl, dr = wheel_increments(v, w, 0.02, CARPET.left_radius, CARPET.right_radius, 2.79122)
    d_length = (dr * CARPET.right_radius + dl * CARPET.left_radius) / 2
    d_theta = (dr * CARPET.right_radius - dl * CARPET.left_radius) * CARPET.inv_separation
    assert np.allclose(d_length, v * 0.02, atol=1e-15)
    assert np.allclose(d_theta, w * 0.02, atol=1e-15)


def test_integrate_odometry_straight_and_spin() -> None:
    # Straight: equal wheel travel moves along the heading.
    r = CARPET.right_radius
    dphi = np.full(100, 0.01)
    x, y, th = integrate_reference(
        dphi * r / CARPET.left_radius, dphi, CARPET.left_radius, r, 2.79122, (1.0, 2.0, np.pi / 2)
    )
    assert x[-1] == pytest.approx(1.0, abs=1e-12)
    assert y[-1] == pytest.approx(2.0 + 100 * 0.01 * r)
    assert th[-1] == pytest.approx(np.pi / 2)
    # Spin: opposite wheel travel turns on the spot by 2 s l.
    x, y, th = integrate_reference(-dphi * r / CARPET.left_radius, dphi, CARPET.left_radius, r, 2.8)
    assert np.abs(x).max() < 1e-15 and np.abs(y).max() < 1e-15
    assert th[-1] == pytest.approx(2 * 100 * 0.01 * r * 2.8)


def test_integrate_odometry_constant_arc_lands_on_the_circle() -> None:
    # Midpoint rule: each step's chord is the exact one to a relative (w dt)^2 / 24.
    steps, dt, v, w = 20000, 0.001, 0.08, 0.2
    dl, dr = wheel_increments(np.full(steps, v), np.full(steps, w), dt, 0.095, 0.096, 2.8)
    x, y, th = integrate_reference(dl, dr, 0.095, 0.096, 2.8)
    radius = v / w
    assert np.hypot(x, y - radius) == pytest.approx(np.full(steps + 1, radius), rel=1e-8)
    assert th[-1] == pytest.approx(w * steps * dt)


def test_wheel_params_separation() -> None:
    assert CARPET.separation == pytest.approx(1 / 2.79122)
    assert CARPET.to_dict()["separation"] == pytest.approx(0.358266, abs=1e-6)


def test_primitive_geometry_is_exact() -> None:
    arc = Primitive("arc", length=np.pi / 2, turn=np.pi / 2, cruise=0.08, ramp=0.5, pause=0.0)
    points, end = primitive_points((0.0, 0.0, 0.0), arc, spacing=0.001)
    # Quarter circle of radius 1 turning left: ends at (1, 1) facing +y.
    assert end == pytest.approx((1.0, 1.0, np.pi / 2))
    assert np.hypot(points[:, 0], points[:, 1] - 1.0) == pytest.approx(np.ones(len(points)))
    line = Primitive("straight", length=0.5, turn=0.0, cruise=0.05, ramp=0.5, pause=1.0)
    _, end = primitive_points((1.0, 1.0, np.pi), line)
    assert end == pytest.approx((0.5, 1.0, np.pi))
    assert line.duration == pytest.approx(0.5 / 0.05 + 0.5 + 1.0)


def test_render_path_covers_each_primitive_exactly(world: World) -> None:
    primitives = (
        Primitive("straight", 0.6, 0.0, 0.07, 0.6, 0.5),
        Primitive("spin", 0.0, -1.2, 0.3, 0.6, 0.5),
        Primitive("arc", 0.9, 1.0, 0.06, 0.6, 0.5),
    )
    plan = Plan(start=(1.0, 1.0, 0.3), start_pause=1.0, primitives=primitives)
    duration = sum(p.duration for p in primitives) + 2.0
    path = render_path(plan, world, duration, DT)
    pose = plan.start
    for primitive in primitives:
        _, pose = primitive_points(pose, primitive)
    assert (path.x[-1], path.y[-1], path.yaw[-1]) == pytest.approx(pose, abs=1e-9)
    assert np.sum(path.v) * DT == pytest.approx(0.6 + 0.9)
    assert np.all(path.v[: round(1.0 / DT)] == 0)  # the start pause
    # Ramps: speed starts and ends near zero, tops at the cruise speed.
    moving = np.flatnonzero(path.kind == KIND_CODE["straight"])
    assert path.v[moving[0]] < 0.001 and path.v[moving].max() == pytest.approx(0.07, rel=0.01)


def test_plan_is_deterministic_for_a_seed(world: World) -> None:
    config = TrajectoryConfig()
    a = plan_trajectory(world, config, 120.0, np.random.default_rng(7))
    b = plan_trajectory(world, config, 120.0, np.random.default_rng(7))
    c = plan_trajectory(world, config, 120.0, np.random.default_rng(8))
    assert a == b
    assert a != c


def test_path_fills_the_duration(paths: dict[int, tuple[Plan, TruePath]]) -> None:
    for plan, path in paths.values():
        assert len(path.x) == round(DURATION / DT) + 1
        assert plan.start_pause + sum(p.duration for p in plan.primitives) >= DURATION
        last_20s = path.kind[-round(20.0 / DT) :]
        assert np.any(last_20s != KIND_CODE["rest"])  # still driving near the end


def test_path_keeps_clear_of_walls_and_obstacles(
    world: World, paths: dict[int, tuple[Plan, TruePath]]
) -> None:
    config = TrajectoryConfig()
    assert config.clearance == pytest.approx(0.35)
    for _, path in paths.values():
        clearance = world.clearance(np.stack([path.x, path.y], axis=1))
        assert clearance.min() >= config.clearance


def test_speeds_stay_below_a_tenth_of_a_metre_per_second(
    paths: dict[int, tuple[Plan, TruePath]],
) -> None:
    for _, path in paths.values():
        assert np.abs(path.v).max() < 0.1
        half_track = 0.36 / 2
        wheel_speeds = np.abs(
            np.stack([path.v - path.w * half_track, path.v + path.w * half_track])
        )
        assert wheel_speeds.max() < 0.1


def test_every_floor_sees_straights_arcs_and_spins(
    world: World, paths: dict[int, tuple[Plan, TruePath]]
) -> None:
    for _, path in paths.values():
        straight = (path.v > 0) & (path.w == 0)
        spin = (path.v == 0) & (path.w != 0)
        arc = (path.v > 0) & (path.w != 0)
        assert np.array_equal(straight, path.kind == KIND_CODE["straight"])
        assert np.array_equal(spin, path.kind == KIND_CODE["spin"])
        assert np.array_equal(arc, path.kind == KIND_CODE["arc"])
        for label in range(len(world.labels)):
            on_floor = path.label_index == label
            for kind in (straight, arc, spin):
                assert np.count_nonzero(on_floor & kind) * DT >= 5.0


def test_path_crosses_floor_boundaries_several_times(
    paths: dict[int, tuple[Plan, TruePath]],
) -> None:
    for _, path in paths.values():
        crossings = np.count_nonzero(np.diff(path.label_index))
        assert crossings >= 4


def test_path_wanders_over_the_room(paths: dict[int, tuple[Plan, TruePath]]) -> None:
    for _, path in paths.values():
        assert np.ptp(path.x) > 1.5 and np.ptp(path.y) > 2.0
        assert np.sum(path.v) * DT > 10.0  # metres driven in 350 s


def test_pose_at_interpolates(paths: dict[int, tuple[Plan, TruePath]]) -> None:
    _, path = paths[0]
    k = 123_456
    x, y, yaw = path.pose_at(np.array([k * DT, (k + 0.5) * DT]))
    assert (x[0], y[0], yaw[0]) == (path.x[k], path.y[k], path.yaw[k])
    assert x[1] == pytest.approx((path.x[k] + path.x[k + 1]) / 2)


def test_a_room_too_small_for_the_robot_is_refused() -> None:
    room = [[0, 0], [0.6, 0], [0.6, 0.6], [0, 0.6]]
    region = {"label": "a", "material": "lino", "polygon": room}
    tiny = world_from_dict({"room": room, "regions": [region]})
    with pytest.raises(PlanningError, match="no free space"):
        plan_trajectory(tiny, TrajectoryConfig(), 10.0, np.random.default_rng(0))
