"""Calibrated parameters (floorcal.calib.params): calibration.json's shape, its reader,
the truth of simulated logs and the parameter vector's layout."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.params import ParameterLayout, truth_of
from floorcal.log.mcap_io import read_session, write_session
from floorcal.log.session import Session
from floorcal.robot.calibration import (
    FLOOR_KEYS,
    Calibration,
    LaserPose,
    ParamsError,
    WheelParams,
    read_calibration,
)

TWO_FLOORS = {
    "floors": {
        "carpet1": {"left_radius": 0.0945, "right_radius": 0.096, "inv_separation": 2.79,
                    "separation": 1 / 2.79},
        "blue_rubber": {"left_radius": 0.095, "right_radius": 0.0955, "inv_separation": 2.8},
    },
    "lasers": {"laser1": {"x": 0.07, "y": -0.139, "yaw": -0.8},
               "laser2": {"x": -0.2, "y": 0.135, "yaw": 2.3}},
    "map_information": 0.99,  # other keys of calibration.json are left alone
}  # fmt: skip


def test_reads_the_json_shape_and_writes_it_back() -> None:
    cal = Calibration.from_dict(TWO_FLOORS, "two floors")
    assert cal.floors["carpet1"] == WheelParams(0.0945, 0.096, 2.79)
    assert cal.lasers["laser2"] == LaserPose(-0.2, 0.135, 2.3)
    data = cal.to_dict()
    assert list(data) == ["floors", "lasers"]
    assert list(data["floors"]) == ["carpet1", "blue_rubber"]
    for entry in data["floors"].values():
        assert tuple(entry) == FLOOR_KEYS
        assert entry["separation"] == 1.0 / entry["inv_separation"]
    assert all(tuple(e) == ("x", "y", "yaw") for e in data["lasers"].values())
    assert json.loads(json.dumps(data)) == data
    assert Calibration.from_dict(data, "again") == cal


def test_flat_names_every_value() -> None:
    flat = Calibration.from_dict(TWO_FLOORS, "two floors").flat()
    assert flat["carpet1.left_radius"] == 0.0945
    assert flat["blue_rubber.separation"] == pytest.approx(1 / 2.8)
    assert flat["laser1.yaw"] == -0.8
    assert len(flat) == 2 * 4 + 2 * 3


def test_missing_sections_read_as_empty() -> None:
    cal = Calibration.from_dict({"lasers": TWO_FLOORS["lasers"]}, "lasers only")
    assert cal.floors == {} and set(cal.lasers) == {"laser1", "laser2"}


def test_read_calibration_file(tmp_path: Path) -> None:
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(TWO_FLOORS))
    cal = read_calibration(path)
    assert cal == Calibration.from_dict(TWO_FLOORS, "x") and cal.source == str(path)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (None, "no such file"),
        ("{", "not valid JSON"),
        ("[1, 2]", "not a JSON object"),
        ('{"floors": [1]}', "floors is not a mapping"),
        ('{"lasers": {"laser1": 3}}', "lasers.laser1 is not a mapping"),
        ('{"lasers": {"laser1": {"x": 1, "yaw": 0}}}', "lasers.laser1 lacks y"),
        ('{"lasers": {"laser1": {"x": "1", "y": 0, "yaw": 0}}}', "lasers.laser1.x = '1' is not"),
        ('{"lasers": {"laser1": {"x": true, "y": 0, "yaw": 0}}}', "lasers.laser1.x = True is not"),
        ('{"lasers": {"laser1": {"x": NaN, "y": 0, "yaw": 0}}}', "lasers.laser1.x = nan is not"),
        ('{"floors": {"a": {"left_radius": 0.1, "right_radius": 0.1, "inv_separation": 0}}}',
         "floors.a.inv_separation = 0 must be positive"),
    ],
)  # fmt: skip
def test_unreadable_files_name_the_file_and_the_reason(
    tmp_path: Path, content: str | None, reason: str
) -> None:
    path = tmp_path / "params.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ParamsError) as info:
        read_calibration(path)
    message = str(info.value)
    assert message.startswith(f"Could not read calibration {path}: ")
    assert reason in message and "\n" not in message
    err = info.value  # no chained traceback: raised from None, or with nothing to chain
    assert err.__cause__ is None and (err.__context__ is None or err.__suppress_context__)


def test_truth_of_a_simulated_log(tmp_path: Path, session: Session) -> None:
    path = tmp_path / "s.mcap"
    write_session(path, session)
    back = read_session(path)
    assert back.source == str(path)
    truth = truth_of(back)
    assert truth is not None and str(path) in truth.source
    assert truth.floors["carpet1"] == WheelParams(0.0945, 0.096, 2.79)
    assert truth.lasers["laser1"] == LaserPose(0.07, -0.139, -0.8)
    back.truth = None
    assert truth_of(back) is None


LAYOUT = ParameterLayout(("carpet1", "blue_rubber"), ("laser1", "laser2"))


def test_layout_three_per_floor_then_three_per_laser() -> None:
    assert LAYOUT.size == 12
    assert LAYOUT.names[:4] == ["carpet1.left_radius", "carpet1.right_radius",
                                "carpet1.inv_separation", "blue_rubber.left_radius"]  # fmt: skip
    assert LAYOUT.names[6:] == ["laser1.x", "laser1.y", "laser1.yaw",
                                "laser2.x", "laser2.y", "laser2.yaw"]  # fmt: skip
    x = np.arange(12.0)
    assert LAYOUT.wheel_slice == slice(0, 6) and LAYOUT.laser_slice == slice(6, 12)
    assert np.array_equal(LAYOUT.wheel_params(x), [[0, 1, 2], [3, 4, 5]])
    assert np.array_equal(LAYOUT.laser_params(x), [[6, 7, 8], [9, 10, 11]])
    assert np.array_equal(LAYOUT.join(LAYOUT.wheel_params(x), LAYOUT.laser_params(x)), x)
    batch = np.stack([x, x + 100])
    assert LAYOUT.wheel_params(batch).shape == (2, 2, 3)
    assert np.array_equal(LAYOUT.laser_params(batch)[1, 0], [106, 107, 108])


def test_layout_vector_and_calibration_round_trip() -> None:
    cal = Calibration.from_dict(TWO_FLOORS, "two floors")
    x = LAYOUT.vector(cal)
    assert np.array_equal(x, [0.0945, 0.096, 2.79, 0.095, 0.0955, 2.8,
                              0.07, -0.139, -0.8, -0.2, 0.135, 2.3])  # fmt: skip
    assert LAYOUT.calibration(x) == cal
    assert np.array_equal(LAYOUT.from_dict(TWO_FLOORS, "two floors"), x)


def test_one_floor_fits_every_floor_and_missing_entries_are_named() -> None:
    one = {"floors": {"any": TWO_FLOORS["floors"]["carpet1"]}, "lasers": TWO_FLOORS["lasers"]}
    x = LAYOUT.from_dict(one, "one floor")
    assert np.array_equal(LAYOUT.wheel_params(x)[0], LAYOUT.wheel_params(x)[1])
    no_floor = {"floors": {"carpet1": TWO_FLOORS["floors"]["carpet1"],
                           "lino": TWO_FLOORS["floors"]["carpet1"]},
                "lasers": TWO_FLOORS["lasers"]}  # fmt: skip
    with pytest.raises(ParamsError, match=r"calibration two: no parameters for floor 'blue_rubb"):
        LAYOUT.from_dict(no_floor, "two")
    no_laser = {**TWO_FLOORS, "lasers": {"laser1": TWO_FLOORS["lasers"]["laser1"]}}
    with pytest.raises(ParamsError, match=r"no pose for laser 'laser2' \(it has: laser1\)"):
        LAYOUT.from_dict(no_laser, "one laser")


def test_separation_follows_inv_separation() -> None:
    w = WheelParams(0.1, 0.1, 1 / 0.33)
    assert math.isclose(w.separation, 0.33) and w.values() == (0.1, 0.1, 1 / 0.33)
