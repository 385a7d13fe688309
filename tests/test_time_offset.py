"""A laser's time offset: in the config, the parameter vector, calibration.json and the
scans' placement, and calibrated from a drive whose scans were stamped late or early.

A scan stamped ``t`` by a laser with time offset ``dt`` was measured at ``t + dt`` by the
wheels' clock; the objectives place it with the robot's pose then.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.config import (
    ConfigError,
    RobotConfig,
    load_robot_config,
    parse_robot_config,
    settings_for,
)
from floorcal.calib.engine import evaluate_params
from floorcal.calib.geometry import ScanGeometry
from floorcal.calib.params import ParameterLayout
from floorcal.calib.problem import CalibrationWarning, Problem, build_problem
from floorcal.cli.main import main
from floorcal.log.mcap_io import read_session, write_session
from floorcal.log.session import Session
from floorcal.robot.calibration import Calibration, LaserPose, ParamsError
from floorcal.robot.integrator import integrate
from floorcal.sim import SimConfig, simulate

# Stamps later (+) or earlier (-) than the measurement: the time offset to find is minus it.
STAMP_SHIFT = {"laser1": 0.06, "laser2": -0.03}


def timed_robot(bounds: tuple[float, float] = (-0.1, 0.1)) -> RobotConfig:
    """The built-in robot with a time offset to calibrate for every laser."""
    robot = load_robot_config(None)
    robot.lasers = {j: {**b, "time_offset": bounds} for j, b in robot.lasers.items()}
    return robot


def shifted(session: Session) -> Session:
    lasers = {j: replace(scans, stamps=scans.stamps + STAMP_SHIFT[j])
              for j, scans in session.lasers.items()}  # fmt: skip
    return replace(session, lasers=lasers)


def problem_of(session: Session, robot: RobotConfig, **settings: object) -> Problem:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        return build_problem(session, robot, settings_for("default", robot, settings))


@pytest.fixture(scope="module")
def short_drive() -> Session:
    config = SimConfig.default()
    config.duration = 30.0
    return simulate(config, seed=2)


def test_the_layout_puts_the_time_offsets_last() -> None:
    layout = ParameterLayout(("a",), ("front", "back"), timed=("back",))
    assert layout.names[-3:] == ["back.y", "back.yaw", "back.time_offset"]
    assert layout.size == 3 + 6 + 1
    x = np.arange(1.0, 11.0)
    rows = layout.laser_rows(x)
    np.testing.assert_array_equal(rows[:, 3], [0.0, 10.0])  # front: not timed, 0
    calibration = layout.calibration(x)
    assert calibration.lasers["back"].time_offset == 10.0
    np.testing.assert_array_equal(layout.vector(calibration), x)


def test_calibration_json_writes_a_time_offset_only_when_there_is_one() -> None:
    still = LaserPose(0.1, 0.0, 0.0)
    late = LaserPose(0.1, 0.0, 0.0, -0.155)
    assert "time_offset" not in still.to_dict()
    data = {"floors": {}, "lasers": {"a": still.to_dict(), "b": late.to_dict()}}
    back = Calibration.from_dict(json.loads(json.dumps(data)), "file")
    assert back.lasers == {"a": still, "b": late}
    data["lasers"]["b"]["time_offset"] = "soon"
    with pytest.raises(ParamsError, match=r"lasers\.b\.time_offset = 'soon' is not a finite"):
        Calibration.from_dict(data, "cal.json")


def test_the_config_takes_time_offset_bounds_and_a_nominal() -> None:
    text = {
        "odometry": {"left_radius": [0.07, 0.08], "right_radius": [0.07, 0.08],
                     "inv_separation": [3.0, 3.1]},
        "lasers": {"laser": {"x": [0.1, 0.2], "y": [-0.1, 0.1], "yaw": [-0.1, 0.1],
                             "time_offset": [-0.3, 0.1]}},
    }  # fmt: skip
    robot = parse_robot_config(text, "robot.yaml")
    assert robot.time_offset_bounds("laser") == (-0.3, 0.1)
    assert robot.nominal_time_offset("laser") == 0.0  # the stamps as they are
    text["nominal"] = {"lasers": {"laser": {"time_offset": -0.1}}}
    assert parse_robot_config(text, "robot.yaml").nominal_time_offset("laser") == -0.1
    text["lasers"]["laser"]["time_offset"] = [0.1, -0.3]
    with pytest.raises(ConfigError, match=r"lasers\.laser\.time_offset has min 0\.1 > max -0\.3"):
        parse_robot_config(text, "robot.yaml")


def test_scans_are_placed_at_their_stamps_plus_the_offset(short_drive: Session) -> None:
    """Against numpy: the odometry integrated at every wheel sample, interpolated at
    each scan's stamp plus its laser's offset."""
    problem = problem_of(short_drive, timed_robot())
    space = problem.space
    assert space.names[-2:] == ["laser1.time_offset", "laser2.time_offset"]
    x = space.from_dict(short_drive.truth, "truth")
    x[space.time_slice] = [0.037, -0.052]
    poses = ScanGeometry(problem).scan_poses(x)
    path = integrate(problem.dphi, problem.floor_of_interval, space.wheel_params(x))
    t = problem.scans.stamp + space.time_offsets(x)[problem.scans.laser]
    inside = (t > problem.wheel_stamps[0]) & (t < problem.wheel_stamps[-1])
    assert inside.mean() > 0.95
    for d in range(3):
        expected = np.interp(t[inside], problem.wheel_stamps, path[:, d])
        np.testing.assert_allclose(poses[inside, d], expected, atol=1e-9)


def test_no_offset_places_scans_as_before(short_drive: Session) -> None:
    """Offsets of zero take the scans' own samples; a tiny offset takes the whole-drive
    path, and the two agree."""
    problem = problem_of(short_drive, timed_robot())
    space = problem.space
    x = space.from_dict(short_drive.truth, "truth")
    x[space.time_slice] = 0.0
    tiny = x.copy()
    tiny[space.time_slice] = 1e-12
    geometry = ScanGeometry(problem)
    np.testing.assert_allclose(geometry.scan_poses(x), geometry.scan_poses(tiny), atol=1e-9)
    plain = problem_of(short_drive, load_robot_config(None))
    same = plain.space.from_dict(short_drive.truth, "truth")
    np.testing.assert_array_equal(ScanGeometry(plain).scan_poses(same), geometry.scan_poses(x))


def test_a_drive_with_late_and_early_stamps_calibrates_its_time_offsets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """150 s of the simulated room, laser1's stamps 60 ms late and laser2's 30 ms early
    (measured: -59.5 and +29.9 ms, spreads 1.6 ms; laser x/y within 0.5 mm)."""
    config = SimConfig.default()
    config.duration = 150.0
    drive = simulate(config, seed=3)
    log = tmp_path / "late.mcap"
    write_session(log, shifted(drive))
    robot = tmp_path / "robot.yaml"
    text = (Path(__file__).parents[1] / "host/floorcal/data/default_robot.yaml").read_text()
    robot.write_text(text.replace("yaw: [", "time_offset: [-0.1, 0.1], yaw: ["))
    assert load_robot_config(robot).time_offset_bounds("laser1") == (-0.1, 0.1)
    out = tmp_path / "cal"
    assert main(["calibrate", str(log), "--config", str(robot), "--out", str(out), "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "laser1.dt" in table and "laser2.dt" in table
    data = json.loads((out / "calibration.json").read_text())
    for laser, shift in STAMP_SHIFT.items():
        found = data["lasers"][laser]["time_offset"]
        assert found == pytest.approx(-shift, abs=0.003), (laser, found)
        assert 0 < data["spread"]["lasers"][laser]["time_offset"] < 0.005
        for key in ("x", "y"):
            true = drive.truth["lasers"][laser][key]
            assert abs(data["lasers"][laser][key] - true) < 0.002, (laser, key)
    # evaluate places the scans with the calibration's offsets: the same map, the same I(m)
    # (of the log as written: its stamps in nanoseconds move a cell border now and then)
    calibration = Calibration.from_dict(data, "calibration.json")
    settings = settings_for("default", load_robot_config(robot), {})
    written = read_session(log)
    again = evaluate_params(written, calibration, settings)
    assert again.map_information == pytest.approx(data["map_information"], rel=1e-9)
    without = replace(calibration, lasers={j: replace(p, time_offset=0.0)
                                           for j, p in calibration.lasers.items()})  # fmt: skip
    assert (evaluate_params(written, without, settings).map_information
            < again.map_information)  # fmt: skip
