"""URG-04LX model: exact ray casting, data-sheet noise, quantisation, stamps."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from floorcal.sim.laser import (
    URG_STEP,
    LaserMount,
    UrgModel,
    cast_rays,
    range_sigma,
    scan_stamps,
    simulate_laser,
)
from floorcal.sim.trajectory import TruePath
from floorcal.sim.world import World, default_world, world_from_dict


def one_floor_room(room: list[list[float]], obstacles: list | None = None) -> World:
    region = {"label": "a", "material": "lino", "polygon": room}
    return world_from_dict({"room": room, "obstacles": obstacles or [], "regions": [region]})


SQUARE = one_floor_room([[-2, -2], [2, -2], [2, 2], [-2, 2]])

NOISELESS = UrgModel(
    near_error=0.0,
    far_error=0.0,
    range_resolution=1e-9,
    dropout_probability=0.0,
    grazing_dropout_probability=0.0,
    stamp_jitter_s=0.0,
    range_max=10.0,
)


def still_path(
    x: float, y: float, yaw: float, duration: float = 2.0, dt: float = 0.001
) -> TruePath:
    n = round(duration / dt)
    return TruePath(
        dt=dt,
        x=np.full(n + 1, x),
        y=np.full(n + 1, y),
        yaw=np.full(n + 1, yaw),
        v=np.zeros(n),
        w=np.zeros(n),
        kind=np.zeros(n, dtype=np.int8),
        label_index=np.zeros(n, dtype=np.int64),
    )


def test_urg_beam_layout() -> None:
    model = UrgModel()
    assert model.beam_count == 681
    assert pytest.approx(np.deg2rad(360 / 1024)) == URG_STEP
    assert model.angle_min == pytest.approx(-340 * URG_STEP)
    assert model.angles[-1] == pytest.approx(340 * URG_STEP)
    assert np.rad2deg(model.angles[-1] - model.angles[0]) == pytest.approx(239.06, abs=0.01)


def test_rays_in_a_square_room_are_exact() -> None:
    angles = np.linspace(-np.pi, np.pi, 2001)[None, :]
    ranges, cos_inc = cast_rays(SQUARE, np.array([[0.0, 0.0]]), angles)
    expected = 2.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    assert ranges == pytest.approx(expected, rel=1e-12)
    assert cos_inc == pytest.approx(
        np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles))), abs=1e-12
    )


def test_rays_from_off_centre_origin_and_many_origins() -> None:
    origins = np.array([[1.0, -0.5], [-1.5, 1.5], [0.0, 0.0]])
    directions = np.array([[0.0, np.pi / 2], [np.pi, -np.pi / 2], [np.pi / 4, -3 * np.pi / 4]])
    ranges, _ = cast_rays(SQUARE, origins, directions)
    assert ranges == pytest.approx(
        np.array([[1.0, 2.5], [0.5, 3.5], [2 * np.sqrt(2), 2 * np.sqrt(2)]]), rel=1e-12
    )


def test_nearest_of_box_and_pillar_occludes() -> None:
    world = one_floor_room(
        [[-3, -3], [3, -3], [3, 3], [-3, 3]],
        [
            {"polygon": [[1, -0.5], [1.5, -0.5], [1.5, 0.5], [1, 0.5]]},
            {"centre": [0, 2], "radius": 0.5},
        ],
    )
    directions = np.array([[0.0, np.pi / 2, np.pi, np.arctan2(2.0, 0.3)]])
    ranges, cos_inc = cast_rays(world, np.zeros((1, 2)), directions)
    assert ranges[0, 0] == pytest.approx(1.0)  # the box front, not the wall at 3
    assert ranges[0, 1] == pytest.approx(1.5)  # the pillar's near side
    assert ranges[0, 2] == pytest.approx(3.0)
    assert cos_inc[0, :3] == pytest.approx([1.0, 1.0, 1.0])
    # An off-centre ray hits the circle where |o + t d - c| = r.
    d = np.array([np.cos(directions[0, 3]), np.sin(directions[0, 3])])
    assert np.hypot(*(ranges[0, 3] * d - [0.0, 2.0])) == pytest.approx(0.5, abs=1e-12)
    assert 0.0 < cos_inc[0, 3] < 1.0


def test_chunking_does_not_change_results(monkeypatch: pytest.MonkeyPatch) -> None:
    world = default_world()
    rng = np.random.default_rng(3)
    origins = rng.uniform((0.5, 0.5), (3.5, 4.5), size=(40, 2))
    directions = rng.uniform(-np.pi, np.pi, size=(40, 681))
    whole, _ = cast_rays(world, origins, directions)
    monkeypatch.setattr("floorcal.sim.laser._CHUNK_ELEMENTS", 1000)
    chunked, _ = cast_rays(world, origins, directions)
    assert np.array_equal(whole, chunked)


def test_noiseless_scan_from_the_laser_origin() -> None:
    mount = LaserMount("front", 0.5, 0.25, np.pi / 2)
    # Robot at the origin facing +x: the laser sits at (0.5, 0.25) facing +y.
    scans = simulate_laser(
        SQUARE, mount, NOISELESS, still_path(0, 0, 0), 1.0, 100.0, np.random.default_rng(0)
    )
    centre_beam = 340  # bearing 0 in the laser frame
    assert scans.ranges[0, centre_beam] == pytest.approx(1.75, abs=1e-6)
    right_beam = centre_beam - 256  # -90 deg: towards +x in the world
    assert scans.ranges[0, right_beam] == pytest.approx(1.5, abs=1e-6)
    assert scans.frame_id == "front" and scans.topic == "/front/scan"
    assert scans.ranges.dtype == np.float32 and scans.ranges.shape == (len(scans), 681)
    assert scans.time_increment == 0.0 and scans.scan_time == pytest.approx(0.1)


def test_ranges_are_whole_millimetres_with_data_sheet_noise() -> None:
    model = replace(UrgModel(), dropout_probability=0.0, grazing_dropout_probability=0.0)
    mount = LaserMount("l", 0.0, 0.0, 0.0)
    ahead = 340  # beam at bearing 0
    for yaw, distance, sigma in ((0.0, 0.8, 0.005), (np.pi, 3.2, 0.016)):
        # From (1.2, 0): 0.8 m to the east wall, 3.2 m to the west wall.
        path = still_path(1.2, 0.0, yaw, duration=60.0)
        scans = simulate_laser(SQUARE, mount, model, path, 60.0, 0.0, np.random.default_rng(1))
        mm = scans.ranges.astype(np.float64) * 1000
        finite = np.isfinite(mm)
        assert np.allclose(mm[finite], np.round(mm[finite]), atol=1e-3)
        errors = scans.ranges[:, ahead].astype(np.float64) - distance
        assert np.std(errors) == pytest.approx(sigma, rel=0.15)
        assert abs(np.mean(errors)) < sigma / 4
    assert range_sigma(model, np.array([0.5, 1.0, 2.0])) == pytest.approx([0.005, 0.005, 0.01])


def test_beyond_range_is_inf_and_dropouts_are_nan() -> None:
    model = replace(UrgModel(), dropout_probability=0.05, grazing_dropout_probability=0.05)
    world = one_floor_room([[-6, -1], [6, -1], [6, 1], [-6, 1]])
    path = still_path(0, 0, 0, 20.0)
    mount = LaserMount("l", 0.0, 0.0, 0.0)
    scans = simulate_laser(world, mount, model, path, 20.0, 0.0, np.random.default_rng(2))
    assert np.all(np.isposinf(scans.ranges[:, 340]))  # 6 m straight ahead > 4 m
    nan_share = np.isnan(scans.ranges).mean()
    assert 0.03 < nan_share < 0.07
    assert not np.any(scans.valid() & (scans.ranges > 4.0))


def test_grazing_returns_drop_out_more() -> None:
    model = replace(UrgModel(), dropout_probability=0.0)
    path = still_path(0.0, -1.9, np.pi / 2, 30.0)
    mount = LaserMount("l", 0.0, 0.0, 0.0)
    scans = simulate_laser(SQUARE, mount, model, path, 30.0, 0.0, np.random.default_rng(4))
    # 0.1 m from the south wall, the outermost beams meet it at grazing angles.
    directions = (np.pi / 2 + model.angles)[None, :]
    _, cos_incidence = cast_rays(SQUARE, np.array([[0.0, -1.9]]), directions)
    grazing = cos_incidence[0] < np.cos(model.grazing_angle)
    assert grazing.sum() > 10
    assert np.isnan(scans.ranges[:, grazing]).mean() == pytest.approx(0.3, abs=0.05)
    assert np.isnan(scans.ranges[:, ~grazing]).mean() == 0.0


def test_stamps_are_periodic_from_the_offset() -> None:
    model = replace(UrgModel(), stamp_jitter_s=0.0)
    times = scan_stamps(model, 0.03, 1.0, np.random.default_rng(0))
    assert times == pytest.approx(0.03 + 0.1 * np.arange(10))
    jittered = scan_stamps(UrgModel(), 0.03, 100.0, np.random.default_rng(0))
    assert np.all(np.diff(jittered) > 0.09)
    assert np.std(jittered - (0.03 + 0.1 * np.arange(len(jittered)))) == pytest.approx(
        0.0005, rel=0.2
    )


def test_scan_points_land_on_the_world(monkeypatch: pytest.MonkeyPatch) -> None:
    """Projecting a scan with the true laser pose puts its returns on walls and obstacles."""
    world: World = default_world()
    mount = LaserMount("laser1", 0.070456, -0.13935, -0.799576)
    path = still_path(2.0, 3.2, 0.7)
    scans = simulate_laser(world, mount, UrgModel(), path, 1.0, 0.0, np.random.default_rng(5))
    c, s = np.cos(0.7), np.sin(0.7)
    ox, oy = 2.0 + c * mount.x - s * mount.y, 3.2 + s * mount.x + c * mount.y
    bearing = 0.7 + mount.yaw + scans.angles
    ok = scans.valid()[0]
    r = scans.ranges[0].astype(np.float64)
    points = np.stack([ox + r * np.cos(bearing), oy + r * np.sin(bearing)], axis=1)[ok]
    assert np.abs(world.clearance(points)).max() < 0.06  # 3 sigma of 1 % at 4 m, + mm
    assert ok.mean() > 0.8


def moving_path(duration: float = 3.0, dt: float = 0.001) -> TruePath:
    """Straight at 0.08 m/s while turning at 0.3 rad/s, from (-1, 0) in SQUARE."""
    n = round(duration / dt)
    t = dt * np.arange(n + 1)
    return TruePath(
        dt=dt,
        x=-1.0 + 0.08 * t,
        y=np.zeros(n + 1),
        yaw=0.3 * t,
        v=np.full(n, 0.08),
        w=np.full(n, 0.3),
        kind=np.ones(n, dtype=np.int8),
        label_index=np.zeros(n, dtype=np.int64),
    )


@pytest.mark.parametrize("latency", [0.0375, 0.1, 0.25])
def test_latency_stamps_scans_later_with_the_same_ranges(latency: float) -> None:
    """Measured at t, stamped t + latency: the same draws and ranges, stamps later by it;
    scans stamped after the session's end are not in it."""
    path, duration = moving_path(), 2.93  # the last scan is measured at 2.911 s
    mount = LaserMount("laser1", 0.07, -0.14, -0.8, time_offset=0.012)
    late = replace(mount, latency=latency)
    model = UrgModel()
    base = simulate_laser(SQUARE, mount, model, path, duration, 0.0, np.random.default_rng(4))
    scans = simulate_laser(SQUARE, late, model, path, duration, 0.0, np.random.default_rng(4))
    kept = len(scans.stamps)
    assert kept == np.count_nonzero(base.stamps + latency <= duration) < len(base.stamps)
    assert np.array_equal(scans.stamps, base.stamps[:kept] + latency)
    assert np.array_equal(scans.ranges, base.ranges[:kept], equal_nan=True)
    assert scans.stamps[-1] <= duration


def test_latency_zero_is_the_default_and_has_no_truth_offset() -> None:
    mount = LaserMount("laser1", 0.07, -0.14, -0.8, time_offset=0.012)
    assert mount.latency == 0.0
    assert mount.as_dict() == {"x": 0.07, "y": -0.14, "yaw": -0.8}
    assert replace(mount, latency=0.03).as_dict() == {
        "x": 0.07, "y": -0.14, "yaw": -0.8, "time_offset": -0.03,
    }  # fmt: skip
