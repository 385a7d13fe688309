"""The whole simulated session: streams, truth, determinism, config overrides."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.params import truth_of
from floorcal.errors import FloorcalError
from floorcal.log.session import Session
from floorcal.robot.kinematics import integrate_reference
from floorcal.sim import (
    DEFAULT_FLOORS,
    FloorRegion,
    LaserMount,
    SimConfig,
    SimError,
    SimResult,
    World,
    WorldError,
    simulate,
    simulate_detailed,
)

EPOCH = 1_700_000_000.0
PARAM_KEYS = ("left_radius", "right_radius", "inv_separation")


@pytest.fixture(scope="module")
def result() -> SimResult:
    config = SimConfig.default()
    config.duration = 150.0
    return simulate_detailed(config, seed=11)


@pytest.fixture(scope="module")
def session(result: SimResult) -> Session:
    return result.session


def short_config(duration: float = 30.0) -> SimConfig:
    config = SimConfig.default()
    config.duration = duration
    return config


def test_default_config_is_the_paper_setup() -> None:
    config = SimConfig.default()
    assert config.duration == 350.0
    assert config.world.name == "paper_room"
    assert config.floors["carpet1"].left_radius == 0.0945349
    assert config.floors["blue_rubber"].inv_separation == 2.80303
    assert [(m.name, m.x, m.y, m.yaw) for m in config.lasers] == [
        ("laser1", 0.070456, -0.13935, -0.799576),
        ("laser2", -0.203149, 0.133731, 2.2913),
    ]
    assert config.encoder.ticks_per_rev == 2000 and config.encoder.rate_hz == 50.0
    assert config.colour.rate_hz == 100.0
    config.validate()


def test_session_streams(session: Session) -> None:
    wheels = session.wheels
    assert wheels is not None
    assert wheels.position.shape == (len(wheels), 2) and wheels.position.dtype == np.float64
    assert wheels.velocity is not None and wheels.velocity.shape == wheels.position.shape
    assert wheels.stamps[0] == EPOCH and np.all(np.diff(wheels.stamps) > 0)
    assert len(wheels) == 150 * 50 + 1
    tick = 2 * np.pi / 2000
    ticks = wheels.position / tick
    assert np.allclose(ticks, np.round(ticks), atol=1e-6)
    assert np.all(wheels.position[0] == 0.0)

    assert set(session.lasers) == {"laser1", "laser2"}
    for name, scans in session.lasers.items():
        assert scans.frame_id == name and scans.topic == f"/{name}/scan"
        assert scans.ranges.shape == (len(scans), 681)
        assert len(scans) == pytest.approx(1500, abs=1)
        assert np.all(np.diff(scans.stamps) > 0.09)
        assert scans.valid().mean() > 0.7
    offsets = [session.lasers[n].stamps[0] - EPOCH for n in ("laser1", "laser2")]
    assert abs(offsets[0] - offsets[1]) > 0.02  # not synchronised

    colour = session.colour
    assert colour is not None and len(colour) == pytest.approx(15000, abs=2)
    assert colour.leds_on.all() and np.all(colour.rgbc > 0)

    floors = session.floor_class
    assert floors is not None and len(floors) == 1501
    assert floors.class_id.dtype == np.uint8
    assert set(floors.label_names()) == {"carpet1", "blue_rubber"}
    names = np.array(["carpet1", "blue_rubber"])
    assert np.array_equal(names[floors.class_id], floors.labels)


def test_truth_has_calibration_json_shape(session: Session) -> None:
    truth = session.truth
    assert truth is not None
    json.dumps(truth)  # small and serialisable
    assert set(truth["floors"]) == {"carpet1", "blue_rubber"}
    for label, values in truth["floors"].items():
        assert set(values) == {"left_radius", "right_radius", "inv_separation", "separation"}
        assert values["separation"] == pytest.approx(1 / values["inv_separation"])
        assert values["left_radius"] == DEFAULT_FLOORS[label].left_radius
    assert truth["lasers"]["laser2"] == {"x": -0.203149, "y": 0.133731, "yaw": 2.2913}
    assert truth["encoder_ticks_per_rev"] == 2000
    assert len(json.dumps(truth)) < 2000


def test_info_is_flat_and_describes_the_run(session: Session) -> None:
    info = session.info
    assert info["seed"] == 11 and info["world"] == "paper_room"
    assert info["duration_s"] == 150.0
    assert all(isinstance(v, (str, int, float, bool)) for v in info.values())


def test_floor_class_follows_the_true_path(result: SimResult) -> None:
    floors = result.session.floor_class
    assert floors is not None
    x, y, _ = result.path.pose_at(floors.stamps - EPOCH)
    world = SimConfig.default().world
    assert np.array_equal(world.floor_at(np.stack([x, y], axis=1)), floors.labels)
    assert np.count_nonzero(np.diff(floors.class_id.astype(int))) >= 2


def _odometry_from_log(session: Session, floors: dict[str, dict[str, float]]):
    """Dead reckoning as the calibration does it: /wheels increments, /floor/class labels."""
    wheels, classes = session.wheels, session.floor_class
    assert wheels is not None and classes is not None
    increments = np.diff(wheels.position, axis=0)
    latest = np.searchsorted(classes.stamps, wheels.stamps[:-1], side="right") - 1
    labels = classes.labels[np.maximum(latest, 0)]
    params = np.array([[floors[str(label)][k] for k in PARAM_KEYS] for label in labels])
    return params, increments


def test_encoders_reproduce_the_path_with_true_parameters(result: SimResult) -> None:
    session = result.session
    start = (result.path.x[0], result.path.y[0], result.path.yaw[0])
    params, dphi = _odometry_from_log(session, session.truth["floors"])
    x, y, th = integrate_reference(dphi[:, 0], dphi[:, 1], *params.T, start=start)
    tx, ty, tth = result.path.pose_at(session.wheels.stamps - EPOCH)
    position_error = np.hypot(x - tx, y - ty).max()
    heading_error = np.abs(th - tth).max()
    assert position_error < 0.03 and heading_error < 0.03
    # Wrong (single-floor) parameters are far worse: the floors matter.
    wrong = {label: session.truth["floors"]["carpet1"] for label in session.truth["floors"]}
    params, _ = _odometry_from_log(session, wrong)
    x, y, th = integrate_reference(dphi[:, 0], dphi[:, 1], *params.T, start=start)
    assert np.abs(th - tth).max() > 3 * heading_error


def test_without_slip_the_fine_wheel_angles_are_exact(result: SimResult) -> None:
    path = result.path
    truth = result.session.truth["floors"]
    table = np.array(
        [[truth[label][k] for k in PARAM_KEYS] for label in ("carpet1", "blue_rubber")]
    )
    params = table[path.label_index]
    dphi = np.diff(result.ideal_wheel_angles, axis=0)
    start = (path.x[0], path.y[0], path.yaw[0])
    x, y, th = integrate_reference(dphi[:, 0], dphi[:, 1], *params.T, start=start)
    assert np.abs(y - path.y).max() < 1e-9
    assert np.abs(x - path.x).max() < 1e-9 and np.abs(th - path.yaw).max() < 1e-9
    slip = result.measured_wheel_angles - result.ideal_wheel_angles
    assert 0 < np.abs(slip).max() < 0.5  # rad: zero-mean random walk, small


def test_wheel_velocity_matches_position_increments(session: Session) -> None:
    wheels = session.wheels
    dt = np.diff(wheels.stamps)[:, None]
    # Velocity is the unquantised mean rate; within a tick of the quantised increments.
    tick = 2 * np.pi / 2000
    assert np.abs(wheels.velocity[1:] * dt - np.diff(wheels.position, axis=0)).max() < 2 * tick


def test_same_seed_same_session_different_seed_different() -> None:
    a = simulate(short_config(), seed=5)
    b = simulate(short_config(), seed=5)
    c = simulate(short_config(), seed=6)
    assert np.array_equal(a.wheels.position, b.wheels.position)
    assert np.array_equal(a.wheels.stamps, b.wheels.stamps)
    for name in a.lasers:
        assert np.array_equal(a.lasers[name].ranges, b.lasers[name].ranges, equal_nan=True)
    assert np.array_equal(a.colour.rgbc, b.colour.rgbc)
    assert np.array_equal(a.floor_class.labels, b.floor_class.labels)
    assert a.truth == b.truth
    assert not np.array_equal(a.wheels.position, c.wheels.position)
    assert not np.array_equal(a.lasers["laser1"].ranges, c.lasers["laser1"].ranges, equal_nan=True)
    assert not np.array_equal(a.colour.rgbc, c.colour.rgbc)


def test_adding_a_laser_keeps_the_drive() -> None:
    config = short_config()
    config.lasers = [*config.lasers, LaserMount("laser3", 0.0, 0.0, np.pi, time_offset=0.03)]
    three = simulate(config, seed=2)
    two = simulate(short_config(), seed=2)
    assert set(three.lasers) == {"laser1", "laser2", "laser3"}
    assert np.array_equal(three.wheels.position, two.wheels.position)
    assert np.array_equal(
        three.lasers["laser1"].ranges, two.lasers["laser1"].ranges, equal_nan=True
    )
    assert set(three.truth["lasers"]) == {"laser1", "laser2", "laser3"}


def test_laser_latency_from_yaml_delays_stamps_and_is_in_the_truth(tmp_path: Path) -> None:
    """lasers.NAME.latency: scans measured as before, stamped that much later; the truth
    gives calibration.json's time_offset (scans measured time_offset after their stamps)."""
    lasers = "lasers:\n  front: {x: 0.1, y: 0.0, yaw: 0.0%s}\n  back: {x: -0.1, y: 0.0, yaw: 3.1}\n"
    path = tmp_path / "sim.yaml"
    path.write_text("duration: 20\nepoch: 0\n" + lasers % ", latency: 0.035")
    config = SimConfig.from_yaml(path)
    assert config.lasers[0].latency == 0.035 and config.lasers[1].latency == 0.0
    late = simulate(config, seed=3)
    path.write_text("duration: 20\nepoch: 0\n" + lasers % "")
    base = simulate(SimConfig.from_yaml(path), seed=3)
    front, front0 = late.lasers["front"], base.lasers["front"]
    kept = len(front.stamps)
    assert kept == np.count_nonzero(front0.stamps + 0.035 <= 20.0)  # none after the end
    assert np.allclose(front.stamps - front0.stamps[:kept], 0.035, rtol=0, atol=1e-12)
    assert np.array_equal(front.ranges, front0.ranges[:kept], equal_nan=True)
    assert np.array_equal(late.lasers["back"].stamps, base.lasers["back"].stamps)
    assert np.array_equal(late.wheels.position, base.wheels.position)
    assert late.truth["lasers"]["front"] == {"x": 0.1, "y": 0.0, "yaw": 0.0, "time_offset": -0.035}
    assert base.truth["lasers"]["front"] == {"x": 0.1, "y": 0.0, "yaw": 0.0}
    assert late.truth["lasers"]["back"] == base.truth["lasers"]["back"]
    truth = truth_of(late)
    assert truth is not None and truth.pose_of("front").time_offset == -0.035
    assert truth.pose_of("back").time_offset == 0.0


def test_a_bad_laser_latency_is_a_one_line_sim_error() -> None:
    for bad in (1.0, -0.001, float("nan"), float("inf")):
        config = short_config()
        config.lasers = [replace(config.lasers[0], latency=bad), config.lasers[1]]
        with pytest.raises(SimError) as info:
            simulate(config)
        message = str(info.value)
        assert message.startswith("lasers.laser1.latency must be in [0, 1) s"), message
        assert "\n" not in message


def test_single_floor_drive_from_yaml(tmp_path: Path) -> None:
    path = tmp_path / "sim.yaml"
    path.write_text("single_floor: marble\nduration: 20\n")
    config = SimConfig.from_yaml(path)
    session = simulate(config, seed=1)
    assert set(session.floor_class.labels.tolist()) == {"marble"}
    assert session.floor_class.class_id.max() == 0
    assert set(session.truth["floors"]) == {"marble"}
    assert session.truth["floor_materials"] == {"marble": "marble"}


def test_yaml_overrides(tmp_path: Path) -> None:
    world = tmp_path / "worlds" / "hall.yaml"
    world.parent.mkdir()
    world.write_text(
        "name: hall\nroom: [[0, 0], [5, 0], [5, 4], [0, 4]]\nregions:\n"
        "  - {label: kitchen, material: lino, polygon: [[0, 0], [5, 0], [5, 4], [0, 4]]}\n"
    )
    path = tmp_path / "sim.yaml"
    path.write_text(
        "world: worlds/hall.yaml\n"
        "duration: 25\n"
        "floors:\n"
        "  kitchen: {left_radius: 0.095, right_radius: 0.0955, separation: 0.36}\n"
        "  carpet1: {left_radius: 0.094}\n"
        "lasers:\n"
        "  front: {x: 0.1, y: 0.0, yaw: 0.0}\n"
        "  back: {x: -0.1, y: 0.0, yaw: 3.14159}\n"
        "encoder: {slip_std: 0.0, ticks_per_rev: 500}\n"
        "laser_model: {dropout_probability: 0.0}\n"
        "colour: {scaling: 0.2}\n"
        "materials: {lino: {red: 0.5}}\n"
    )
    config = SimConfig.from_yaml(path)
    assert config.world.name == "hall" and config.duration == 25.0
    assert config.floors["kitchen"].inv_separation == pytest.approx(1 / 0.36)
    assert config.floors["carpet1"].left_radius == 0.094
    assert config.floors["carpet1"].right_radius == DEFAULT_FLOORS["carpet1"].right_radius
    assert [m.name for m in config.lasers] == ["front", "back"]
    assert config.lasers[0].time_offset != config.lasers[1].time_offset
    assert config.encoder.slip_std == 0.0 and config.encoder.ticks_per_rev == 500
    assert config.colour.scaling == 0.2 and config.materials["lino"].red == 0.5
    session = simulate(config, seed=0)
    assert set(session.lasers) == {"front", "back"}
    assert session.truth["floors"]["kitchen"]["separation"] == pytest.approx(0.36)
    assert session.truth["encoder_ticks_per_rev"] == 500


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("duration: -5\n", "duration must be in"),
        ("duration: soon\n", "duration must be a number"),
        ("speed: 3\n", "unknown key 'speed'"),
        ("encoder: {ticks: 10}\n", "encoder: unknown key 'ticks'"),
        ("encoder: {ticks_per_rev: 1.5}\n", "must be an integer"),
        ("colour: {scaling: 0.5}\n", "colour.scaling must be one of"),
        ("lasers: {a: {x: 0, y: 0}}\n", "lasers.a: missing key 'yaw'"),
        ("lasers: {'bad name': {x: 0, y: 0, yaw: 0}}\n", "not a ROS name"),
        ("single_floor: wood\n", "unknown material 'wood'"),
        ("floors: {new_floor: {left_radius: 0.09}}\n", "missing key"),
        ("floors: {carpet1: {left_radius: -1}}\n", "floors.carpet1.left_radius must be > 0"),
        ("trajectory: {max_speed: 0.2}\n", "max_speed < 0.1"),
        ("world: [1, 2]\n", "world must be"),
        ("duration: [\n", "YAML syntax error"),
        ("- a\n", "config must be a mapping"),
        ("materials: {lino: {blue: 2}}\n", "materials.lino.blue must be in (0, 1]"),
        ("lasers: {a: {x: 0, y: 0, yaw: 0, latency: 1.5}}\n", "a.latency must be in [0, 1) s"),
        ("lasers: {a: {x: 0, y: 0, yaw: 0, latency: -0.01}}\n", "lasers.a.latency must be in"),
        ("lasers: {a: {x: 0, y: 0, yaw: 0, latency: .nan}}\n", "lasers.a.latency must be finite"),
        ("lasers: {a: {x: 0, y: 0, yaw: 0, latency: late}}\n", "lasers.a.latency must be a number"),
    ],
)
def test_bad_config_values_give_one_line_errors(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "sim.yaml"
    path.write_text(text)
    with pytest.raises(SimError) as info:
        SimConfig.from_yaml(path)
    message = str(info.value)
    assert fragment in message, message
    assert message.startswith(str(path)) and "\n" not in message
    assert isinstance(info.value, FloorcalError)


def test_missing_world_file_is_a_world_error(tmp_path: Path) -> None:
    path = tmp_path / "sim.yaml"
    path.write_text("world: nowhere.yaml\n")
    with pytest.raises(WorldError, match=r"nowhere\.yaml: cannot read"):
        SimConfig.from_yaml(path)
    with pytest.raises(SimError, match="cannot read"):
        SimConfig.from_yaml(tmp_path / "absent.yaml")


def test_world_floor_without_truth_is_refused(tmp_path: Path) -> None:
    world = tmp_path / "w.yaml"
    world.write_text(
        "room: [[0, 0], [4, 0], [4, 4], [0, 4]]\nregions:\n"
        "  - {label: attic, material: lino, polygon: [[0, 0], [4, 0], [4, 4], [0, 4]]}\n"
    )
    path = tmp_path / "sim.yaml"
    path.write_text("world: w.yaml\n")
    with pytest.raises(SimError, match="no odometry truth for floor 'attic'"):
        SimConfig.from_yaml(path)


def test_a_world_whose_regions_leave_gaps_is_refused() -> None:
    base = SimConfig.default().world
    half = FloorRegion(
        "carpet1", "carpet1", np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]])
    )
    config = short_config(60.0)
    config.world = World("gappy", base.room, base.obstacle_polygons, regions=(half,))
    with pytest.raises(SimError, match="drove off every floor region"):
        simulate(config)


def test_programmatic_misuse_is_a_sim_error() -> None:
    config = short_config()
    config.duration = 0.0
    with pytest.raises(SimError, match="duration"):
        simulate(config)
    with pytest.raises(SimError, match="seed"):
        simulate(short_config(), seed=-1)
    config = short_config()
    config.colour = replace(config.colour, mount_x=0.5)
    with pytest.raises(SimError, match="under the robot"):
        simulate(config)


def test_the_corridor_drive_runs_its_length_with_every_kind_on_every_floor() -> None:
    """A long world gets the long-world pacing; the rooms keep the old one (their plans
    are pinned bit for bit by tests/test_log_messages.py)."""
    from floorcal.sim.trajectory import (
        KIND_CODE,
        LONG_PACING,
        ROOM_PACING,
        TrajectoryConfig,
        _Planner,
        plan_trajectory,
        render_path,
    )
    from floorcal.sim.world import builtin_world_names, builtin_world_path, load_world

    config = TrajectoryConfig()
    for name in builtin_world_names():
        planner = _Planner(load_world(builtin_world_path(name)), config, np.random.default_rng())
        assert planner.pacing is (LONG_PACING if name == "corridor" else ROOM_PACING), name
    world = load_world(builtin_world_path("corridor"))
    assert world.labels == ("lino", "carpet2", "marble")
    plan = plan_trajectory(world, config, 600.0, np.random.default_rng(7))
    path = render_path(plan, world, 600.0, 0.001)
    assert path.x.min() < 1.0 and path.x.max() > 10.9
    assert np.count_nonzero(np.diff(path.label_index)) >= 4
    for index, label in enumerate(world.labels):
        on = path.label_index == index
        assert np.count_nonzero(on) * path.dt > 60.0, label
        for kind in ("straight", "arc", "spin"):
            seconds = np.count_nonzero(on & (path.kind == KIND_CODE[kind])) * path.dt
            assert seconds > 5.0, (label, kind, seconds)
