"""BreezySLAM Mines rover logs: conversion to a session, the convert command, calibration."""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import CalibrationResult, Calibrator
from floorcal.calib.objective import MapObjective
from floorcal.calib.problem import build_problem
from floorcal.cli import main as cli_main
from floorcal.log.breezyslam import (
    BEAMS,
    NOMINAL_PARAMETERS,
    BreezySlamError,
    read_breezyslam,
    rover_config_path,
)
from floorcal.log.mcap_io import read_session, write_session
from floorcal.log.session import Session

# The BreezySLAM rover logs are not part of the project: set FLOORCAL_BREEZYSLAM_DATA, or
# keep them in the team data folder beside the checkout (as CI does); else these tests skip.
_BESIDE = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "breezyslam-mines"
_WORKPLACE = Path("/work/shared/data/real/breezyslam-mines")
DATA = Path(os.environ.get("FLOORCAL_BREEZYSLAM_DATA", _BESIDE if _BESIDE.is_dir() else _WORKPLACE))
SCANS = {"exp1": 756, "exp2": 641}
REPEATED = {"exp1": [396, 397, 604, 605], "exp2": [238, 555, 557, 558]}  # stale scans

needs_data = pytest.mark.skipif(
    not all((DATA / f"{n}.dat").is_file() for n in SCANS),
    reason=f"BreezySLAM logs not found in {DATA} (set FLOORCAL_BREEZYSLAM_DATA)",
)


@pytest.fixture(scope="module")
def real() -> dict[str, Session]:
    if not all((DATA / f"{n}.dat").is_file() for n in SCANS):
        pytest.skip(f"BreezySLAM logs not found in {DATA}")
    return {n: read_breezyslam(DATA / f"{n}.dat") for n in SCANS}


def _line(stamp_us: int, left: int = 100, right: int = 200, ranges: list[str] | None = None) -> str:
    """One synthetic line of the format: 24 header fields, 682 ranges, 1 trailing field."""
    header = [str(stamp_us), "14000", str(left), str(right), *(["0"] * 20)]
    body = ranges if ranges is not None else ["1500"] * BEAMS
    return " ".join([*header, *body, "0"])


def _write(tmp_path: Path, lines: list[str], name: str = "log.dat") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="ascii")
    return path


def _cli(*argv: str) -> int:
    return cli_main.main(list(argv))


# ---------------------------------------------------------------- the real logs


@needs_data
@pytest.mark.parametrize("name", sorted(SCANS))
def test_real_logs_convert(real: dict[str, Session], name: str) -> None:
    session = real[name]
    assert set(session.lasers) == {"laser"} and session.floor_class is None
    laser = session.lasers["laser"]
    assert laser.ranges.shape == (SCANS[name], BEAMS) and laser.ranges.dtype == np.float32
    assert laser.angle_min == pytest.approx((44 - 384) * 2 * math.pi / 1024)
    assert laser.angle_increment == pytest.approx(2 * math.pi / 1024)
    raw = np.array(
        [line.split()[24 : 24 + BEAMS] for line in (DATA / f"{name}.dat").open()], dtype=float
    )
    assert np.array_equal(np.isnan(laser.ranges), raw == 0)  # NaN exactly where 0 mm
    hit = raw > 0
    assert np.allclose(laser.ranges[hit], raw[hit] / 1000.0, atol=1e-6)  # metres
    assert 4.0 < np.nanmax(laser.ranges) <= laser.range_max
    wheels = session.wheels
    assert wheels is not None and len(wheels) == SCANS[name]
    assert np.all(np.diff(wheels.stamps) > 0)  # monotone in time
    assert np.array_equal(wheels.stamps, laser.stamps)  # one line, one stamp
    assert 40.0 < float(np.ptp(wheels.stamps)) < 80.0  # seconds, not microseconds
    # ~44 m of travel at the nominal 77 mm radius and 2000 ticks per revolution.
    travel = 0.077 * float(np.abs(np.diff(wheels.position.mean(axis=1))).sum())
    assert 40.0 < travel < 50.0
    assert session.info["file"] == f"{name}.dat"
    assert session.info["repeated_scan_lines"] == REPEATED[name]


@needs_data
def test_round_trip_through_mcap(real: dict[str, Session], tmp_path: Path) -> None:
    session = real["exp2"]
    out = tmp_path / "exp2.mcap"
    write_session(out, session)
    back = read_session(out)
    assert back.wheels is not None and session.wheels is not None
    assert np.allclose(back.t0 + back.wheels.stamps, session.wheels.stamps, rtol=0, atol=1e-9)
    assert np.array_equal(back.wheels.position, session.wheels.position)
    a, b = session.lasers["laser"], back.lasers["laser"]
    assert b.topic == "/laser/scan" and b.frame_id == "laser"
    assert np.array_equal(a.ranges, b.ranges, equal_nan=True)
    assert b.angle_min == pytest.approx(a.angle_min, abs=1e-6)
    assert b.angle_increment == pytest.approx(a.angle_increment, rel=1e-6)
    assert (b.range_min, b.range_max) == pytest.approx((a.range_min, a.range_max))
    assert back.info == session.info and back.truth is None and back.floor_class is None


# ---------------------------------------------------------------- malformed input


@pytest.mark.parametrize(
    ("lines", "line", "words"),
    [
        ([_line(1000), _line(2000), _line(3000)[: -len(" 0")]], 3, "fields"),
        ([_line(1000), _line(2000).replace(" 14000 ", " 14x00 ", 1)], 2, "not a number"),
        ([_line(1000), _line(900)], 2, "timestamp"),
        ([_line(1000), _line(1000)], 2, "timestamp"),
        ([_line(1000, ranges=["12.5"] * BEAMS)], 1, "whole number"),
        ([_line(1000, ranges=["-3"] * BEAMS)], 1, "negative"),
        ([_line(1000), _line(2000).replace("2000", "2e3", 1)], 2, "whole number"),
        ([_line(1000), "", _line(2000), _line(3000, ranges=["nan"] * BEAMS)], 4, "not a number"),
    ],
    ids=["count", "text", "backwards", "repeated", "fraction", "negative", "stamp", "nan"],
)
def test_malformed_lines_name_file_and_line(
    tmp_path: Path, lines: list[str], line: int, words: str
) -> None:
    path = _write(tmp_path, lines)
    with pytest.raises(BreezySlamError) as info:
        read_breezyslam(path)
    text = str(info.value)
    assert str(path) in text and f"line {line}:" in text and words in text
    assert "\n" not in text
    assert info.value.__cause__ is None and info.value.__suppress_context__


def test_empty_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(BreezySlamError, match="no scan lines"):
        read_breezyslam(_write(tmp_path, [""]))
    with pytest.raises(BreezySlamError, match="no such file"):
        read_breezyslam(tmp_path / "nope.dat")
    binary = tmp_path / "bin.dat"
    binary.write_bytes(_line(1000).encode() + b"\n\xff\xfe\n")
    with pytest.raises(BreezySlamError, match="line 2: not ASCII"):
        read_breezyslam(binary)


def test_ticks_per_rev_scales_the_wheel_angles(tmp_path: Path) -> None:
    path = _write(tmp_path, [_line(1_000_000, 0, 0), _line(1_100_000, 500, 1000)])
    session = read_breezyslam(path, ticks_per_rev=1000)
    assert session.wheels is not None
    assert np.allclose(session.wheels.position[-1], [math.pi, 2 * math.pi])
    assert np.allclose(session.wheels.stamps, [1.0, 1.1])
    assert session.info["repeated_scan_lines"] == [2]  # the same 682 ranges twice
    with pytest.raises(BreezySlamError, match="ticks per revolution"):
        read_breezyslam(path, ticks_per_rev=0)


# ---------------------------------------------------------------- the command


def test_convert_command_writes_then_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = _write(tmp_path, [_line(1_000_000 + 100_000 * k, k, 2 * k) for k in range(6)])
    out = tmp_path / "out.mcap"
    assert _cli("convert", "breezyslam", str(source), "--out", str(out)) == 0
    assert len(read_session(out).lasers["laser"]) == 6
    before = out.read_bytes()
    capsys.readouterr()
    assert _cli("convert", "breezyslam", str(source), "--out", str(out)) == 1
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and err.count("\n") == 1
    assert out.read_bytes() == before
    args = ("convert", "breezyslam", str(source), "--out", str(out), "--force")
    assert _cli(*args, "--ticks-per-rev", "1000") == 0
    wheels = read_session(out).wheels
    assert wheels is not None and wheels.position[-1, 1] == pytest.approx(10 * 2 * math.pi / 1000)


def test_convert_command_bad_input_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _write(tmp_path, [_line(2000), _line(1000)])
    out = tmp_path / "out.mcap"
    assert _cli("convert", "breezyslam", str(bad), "--out", str(out)) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line 2" in err and "Traceback" not in err
    assert not out.exists()


# ---------------------------------------------------------------- calibration


@pytest.fixture(scope="module")
def calibrated(real: dict[str, Session]) -> dict[str, CalibrationResult]:
    """Both logs calibrated with the rover config, the paper preset on a small budget
    (I(m) as its objective; the rover config holds only bounds and nominal values)."""
    config = load_robot_config(rover_config_path())
    assert set(config.lasers) == {"laser"} and not config.floors
    assert config.calibration == {}  # what the robot is, no calibration settings
    # Every 20th scan and 10 generations: a few seconds, still a clear gain over nominal.
    overrides = {"scan_step": 20, "generations": 10, "swarm_size": 40, "seed": 0,
                 "objective": "map_information", "restarts": 1}  # fmt: skip
    settings = settings_for("paper", config, overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. observability notes; not under test here
        return {n: Calibrator(config, settings).fit(s) for n, s in real.items()}


@needs_data
@pytest.mark.parametrize("name", sorted(SCANS))
def test_calibration_beats_the_nominal_rover(
    calibrated: dict[str, CalibrationResult], real: dict[str, Session], name: str
) -> None:
    """By the objective it optimised (I(m) of its own scans): the quick paper preset's
    result need not beat the nominal on the reported map of every 5th scan."""
    result = calibrated[name]
    problem = result.problem
    assert problem.space.floors == ("default",)
    nominal = problem.space.from_dict(NOMINAL_PARAMETERS, "nominal rover")
    assert np.allclose(nominal, problem.space.nominal_point)  # the config's nominal: section
    assert np.all((problem.space.lower <= nominal) & (nominal <= problem.space.upper))
    reported = MapObjective(problem)
    assert reported.information(result.x) == pytest.approx(result.map_information)
    at_nominal = reported.information(problem.space.nominal_point)
    assert at_nominal == pytest.approx(result.nominal_map_information)
    searched = MapObjective(build_problem(real[name], load_robot_config(rover_config_path()),
                                          result.settings))  # fmt: skip
    assert searched.information(result.x) > searched.information(nominal) + 0.01
    assert np.all((problem.space.lower <= result.x) & (result.x <= problem.space.upper))


def _scans_off_grid(result: CalibrationResult) -> int:
    poses = MapObjective(result.problem).scan_poses(result.x)
    g = result.problem.grid
    fx = (poses[:, 0] - g.x0) / g.resolution
    fy = (poses[:, 1] - g.y0) / g.resolution
    return int(np.sum(~((fx >= 0) & (fx < g.width) & (fy >= 0) & (fy < g.height))))


@needs_data
@pytest.mark.parametrize("name", sorted(SCANS))
def test_calibrated_scans_stay_on_the_grid(
    calibrated: dict[str, CalibrationResult], name: str
) -> None:
    # A scan whose robot position leaves the grid is skipped by the objective, so a
    # long drive could raise I(m) by pushing scans off the map; the grid must hold them.
    assert _scans_off_grid(calibrated[name]) == 0
