"""Calibration engine and commands: presets, bad logs and configs, outputs, evaluate, compare."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.config import PRESETS, ConfigError, load_robot_config, settings_for
from floorcal.calib.engine import Calibrator, evaluate_params
from floorcal.calib.problem import CalibrationWarning, ProblemError, build_problem
from floorcal.cli.compare import consistency
from floorcal.cli.main import main
from floorcal.log.mcap_io import write_session
from floorcal.log.session import Session, WheelData
from floorcal.robot.calibration import Calibration
from floorcal.sim import SimConfig, simulate

FAST = {"generations": 4, "swarm_size": 10, "refine_evaluations": 60, "spread_evaluations": 30}


@pytest.fixture(scope="module")
def drive() -> Session:
    config = SimConfig.default()
    config.duration = 90.0
    return simulate(config, seed=5)


@pytest.fixture(scope="module")
def drive_log(drive: Session, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "drive.mcap"
    write_session(path, drive)
    return path


def fast_args(**extra: object) -> list[str]:
    out = []
    for k, v in {**FAST, **extra}.items():
        out += ["--set", f"{k}={v}"]
    return [*out, "--quiet"]


def test_paper_preset_is_the_papers_settings() -> None:
    p = PRESETS["paper"]
    assert (p.scan_step, p.swarm_size, p.generations, p.informants) == (100, 40, 40, 3)
    assert p.projection == "virtual" and p.objective == "map_information"
    assert p.asynchronous and p.refine_evaluations == 0 and p.resolution == 0.025
    robot = load_robot_config(None)  # Table II bounds
    assert robot.odometry["left_radius"] == (0.093, 0.099)
    assert robot.odometry["inv_separation"] == (2.765, 2.84)
    assert robot.lasers["laser1"] == {"x": (0.06, 0.08), "y": (-0.145, -0.125),
                                      "yaw": (-0.8154, -0.7754)}  # fmt: skip
    assert robot.lasers["laser2"]["yaw"] == (2.2, 2.4)


def test_a_laser_missing_from_the_log(drive: Session) -> None:
    session = Session(drive.wheels, {"laser1": drive.lasers["laser1"]}, None, drive.floor_class)
    robot = load_robot_config(None)
    with pytest.raises(
        ProblemError, match=r"laser\(s\) laser2 named in the config .* not in the log"
    ):
        build_problem(session, robot, settings_for("paper", robot))


def test_no_wheel_data(drive: Session) -> None:
    session = Session(None, drive.lasers, None, drive.floor_class)
    robot = load_robot_config(None)
    with pytest.raises(ProblemError, match="no wheel data"):
        build_problem(session, robot, settings_for("paper", robot))


def test_too_few_scans(drive: Session) -> None:
    robot = load_robot_config(None)
    with pytest.raises(ProblemError, match="too few usable scans"):
        build_problem(drive, robot, settings_for("paper", robot, {"scan_step": 400}))


def test_nan_ranges_are_no_returns(drive: Session) -> None:
    robot = load_robot_config(None)
    settings = settings_for("paper", robot)
    clean = build_problem(drive, robot, settings)
    scans = drive.lasers["laser1"]
    dirty = scans.ranges.copy()
    dirty[:, ::3] = np.nan
    broken = Session(drive.wheels, {**drive.lasers}, None, drive.floor_class)
    broken.lasers["laser1"] = type(scans)(**{**scans.__dict__, "ranges": dirty})
    problem = build_problem(broken, robot, settings)
    assert np.all(np.isfinite(problem.scans.ranges))
    assert problem.scans.ranges.size < clean.scans.ranges.size


def test_straight_only_drive_warns_about_what_is_missing(drive: Session) -> None:
    assert drive.wheels is not None
    t = drive.wheels.stamps
    straight = np.cumsum(np.full((len(t), 2), 0.01), axis=0)  # both wheels alike: no turning
    session = Session(WheelData(t, straight), drive.lasers, None, None)
    robot = load_robot_config(None)
    with pytest.warns(CalibrationWarning, match="no turns on the spot and no arcs"):
        Calibrator(robot, settings_for("paper", robot)).prepare(session)


def write_yaml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("odometry: {left_radius: [0.099, 0.093], right_radius: [0.09, 0.1], "
         "inv_separation: [2.7, 2.9]}\nlasers: {laser1: {x: [0, 1], y: [0, 1], yaw: [0, 1]}}",
         "min 0.099 > max 0.093"),
        ("odometry: {left_radius: [0.09, 0.1]}\nlasers: {}", "odometry lacks right_radius"),
        ("odometry: {left_radius: [0.09, 0.1], right_radius: [0.09, 0.1], "
         "inv_separation: [2.7, 2.9]}\nlasers: {laser1: {x: [0, 1], y: 3, yaw: [0, 1]}}",
         "lasers.laser1.y must be [min, max]"),
        ("odometry: [1, 2", "YAML syntax error"),
    ],
)  # fmt: skip
def test_bad_configs(tmp_path: Path, text: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        load_robot_config(write_yaml(tmp_path / "robot.yaml", text))


def test_unknown_and_bad_settings() -> None:
    robot = load_robot_config(None)
    with pytest.raises(ConfigError, match=r"unknown setting calibration\.speed"):
        settings_for("paper", robot, {"speed": 3})
    with pytest.raises(ConfigError, match=r"calibration\.scan_step must be 1 or more"):
        settings_for("paper", robot, {"scan_step": 0})
    with pytest.raises(ConfigError, match="projection"):
        settings_for("paper", robot, {"projection": "sideways"})


def test_consistency_is_eq_10() -> None:
    assert consistency(0.0945349, 0.0951182) == pytest.approx(
        abs(0.0945349 - 0.0951182) / ((0.0945349 + 0.0951182) / 2)
    )


def test_calibrate_evaluate_compare_commands(
    drive_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cal"
    assert main(["calibrate", str(drive_log), "--out", str(out), *fast_args()]) == 0
    shown = capsys.readouterr().out
    assert "laser1.x" in shown and "I(m) =" in shown
    data = json.loads((out / "calibration.json").read_text())
    for key in ("floors", "lasers", "map_information", "evaluations", "elapsed_s", "history"):
        assert key in data
    assert set(data["lasers"]) == {"laser1", "laser2"}
    assert set(data["floors"]) == {"carpet1", "blue_rubber"}
    for f in data["floors"].values():
        assert f["separation"] == pytest.approx(1 / f["inv_separation"])
    assert 0 < data["map_information"] <= 1
    for name in ("calibration.yaml", "map.pgm", "map.yaml", "map.png", "mi.png"):
        assert (out / name).stat().st_size > 0

    # Results already there are not overwritten without --force.
    before = (out / "calibration.json").read_bytes()
    assert main(["calibrate", str(drive_log), "--out", str(out), *fast_args()]) == 1
    assert (out / "calibration.json").read_bytes() == before

    ev = tmp_path / "ev"
    assert main(["evaluate", str(drive_log), "--params", str(out / "calibration.json"),
                 "--out", str(ev)]) == 0  # fmt: skip
    evaluation = json.loads((ev / "evaluation.json").read_text())
    assert evaluation["map_information"] == pytest.approx(data["map_information"], abs=1e-9)

    other = tmp_path / "cal2"
    assert main(["calibrate", str(drive_log), "--out", str(other), *fast_args(seed=7)]) == 0
    capsys.readouterr()
    assert main(["compare", str(out / "calibration.json"), str(other / "calibration.json")]) == 0
    table = capsys.readouterr().out
    assert "carpet1.left_radius" in table and "max S(i)" in table


def test_evaluate_with_hand_written_nominal_values(drive: Session, tmp_path: Path) -> None:
    nominal = {
        "floors": {"any": {"left_radius": 0.096, "right_radius": 0.096, "inv_separation": 2.8}},
        "lasers": {"laser1": {"x": 0.07, "y": -0.135, "yaw": -0.795},
                   "laser2": {"x": -0.2, "y": 0.135, "yaw": 2.3}},
    }  # fmt: skip
    robot = load_robot_config(None)
    result = evaluate_params(
        drive, Calibration.from_dict(nominal, "nominal"), settings_for("paper", robot)
    )
    assert 0.5 < result.map_information < 1
    assert set(result.problem.space.floors) == {"carpet1", "blue_rubber"}


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "floorcal.cli.main", *args],
                          capture_output=True, text=True, check=False)  # fmt: skip


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["calibrate", "NOFILE.mcap", "--out", "D"], "no such file"),
        (["calibrate", "LOG", "--out", "D", "--config", "NOFILE.yaml"], "no such file"),
        (["calibrate", "LOG", "--out", "D", "--set", "scan_step=-3"], "scan_step"),
        (["calibrate", "LOG", "--out", "D", "--set", "oops"], "KEY=VALUE"),
        (["calibrate", "LOG", "--out", "D", "--preset", "fast"], "invalid choice"),
        (["evaluate", "LOG", "--params", "NOFILE.json", "--out", "D"], "no such file"),
        (["compare", "NOFILE.json", "NOFILE2.json"], "no such file"),
    ],
)
def test_bad_input_gives_one_line(
    drive_log: Path, tmp_path: Path, args: list[str], fragment: str
) -> None:
    args = [str(drive_log) if a == "LOG" else str(tmp_path / "d") if a == "D" else a for a in args]
    r = run_cli(*args)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0, r.stderr
    assert fragment in r.stderr


def test_list_configs_needs_no_log() -> None:
    r = run_cli("calibrate", "--list-configs")
    assert r.returncode == 0 and r.stderr == ""
    lines = r.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["breezyslam_rover", "default_robot"]
    assert "BreezySLAM" in lines[0] and "without --config" in lines[1]
    missing = run_cli("calibrate", "--out", "D")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert "required: LOG.mcap" in missing.stderr


def test_config_by_name(drive_log: Path, tmp_path: Path) -> None:
    r = run_cli("calibrate", str(drive_log), "--config", "breezy", "--out", str(tmp_path / "o"))
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "breezyslam_rover, default_robot" in r.stderr and not (tmp_path / "o").exists()
    out = tmp_path / "cal"
    assert main(["calibrate", str(drive_log), "--config", "default_robot", "--out", str(out),
                 *fast_args()]) == 0  # fmt: skip
    assert set(json.loads((out / "calibration.json").read_text())["lasers"]) == {"laser1",
                                                                                 "laser2"}


def test_short_floor_runs_join_the_floor_before() -> None:
    from floorcal.calib.problem import merge_short_runs

    t = np.arange(12) * 0.8  # a classifier's decisions every 0.8 s
    labels = np.array(["a"] * 5 + ["b"] * 2 + ["a"] * 3 + ["c"] * 2)
    msgs: list[str] = []
    with pytest.warns(CalibrationWarning, match="merged"):
        out = merge_short_runs(t, labels, 2.0, msgs)
    # The 1.6 s run of b joins a; c at the end lasts 0.8 s and joins a too.
    assert list(out) == ["a"] * 12
    assert list(merge_short_runs(t, labels, 0.0, [])) == list(labels)
    start = np.array(["x"] + ["y"] * 11)  # a short first run takes the label after it
    with pytest.warns(CalibrationWarning):
        assert list(merge_short_runs(t, start, 2.0, [])) == ["y"] * 12


def test_a_subset_equals_a_problem_built_with_its_settings(drive: Session) -> None:
    from dataclasses import fields

    robot = load_robot_config(None)
    # The steps as given: no bounds on the search's scan counts.
    settings = settings_for("default", robot, {"search_scans": 0, "search_max_scans": 0})
    problem = build_problem(drive, robot, settings)
    for change in ({"scan_step": 5}, {"scan_step": 10, "scan_offset": 5}, {"beam_step": 1}):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a subset issues no warning again
            subset = problem.subset(**change)
        fresh = build_problem(drive, robot, replace(settings, **change))
        assert subset.settings == fresh.settings and subset.grid == fresh.grid
        for f in fields(fresh.scans):
            assert np.array_equal(getattr(subset.scans, f.name), getattr(fresh.scans, f.name))
        assert subset.warnings is problem.warnings
    assert problem.subset(scan_step=settings.scan_step) is problem


def test_warnings_are_issued_once_per_calibration(drive: Session) -> None:
    robot = load_robot_config(None)
    settings = settings_for("default", robot, {**FAST, "min_floor_run_s": 30.0})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = Calibrator(robot, settings).fit(drive)
    texts = [str(w.message) for w in caught if w.category is CalibrationWarning]
    assert texts and texts == result.warnings
    assert len(set(texts)) == len(texts)


def test_refinement_is_seeded_and_leaves_numpy_global_state_alone(drive: Session) -> None:
    from floorcal.calib.stage import Progress

    robot = load_robot_config(None)
    settings = settings_for("default", robot, {**FAST, "seed": 0})
    seen: list[Progress] = []
    np.random.seed(123)
    state = np.random.get_state()[1].copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        first = Calibrator(robot, settings, progress=seen.append).fit(drive)
        again = Calibrator(robot, settings).fit(drive)
        other = Calibrator(robot, replace(settings, seed=1)).fit(drive)
    assert np.array_equal(np.random.get_state()[1], state)
    assert np.array_equal(first.x, again.x) and np.array_equal(first.spread, again.spread)
    assert first.history == again.history
    assert not np.array_equal(first.x, other.x)
    # Progress reports every stage in order for each objective the default runs (named
    # in every report), each stage with its own 1-based count, then the checks.
    objectives = list(dict.fromkeys(p.objective for p in seen))
    ran = list(first.checks["objective_choice"]["candidates"])  # thinness only if needed
    assert objectives == ran and ran[0] == "crispness" and seen[-1].stage == "checks"
    for name in objectives:
        stages = [p.stage for p in seen if p.objective == name and p.stage != "checks"]
        assert stages == sorted(stages, key=["swarm", "refine", "spread"].index), name
        refine = [p for p in seen if p.stage == "refine" and p.objective == name]
        assert [p.generation for p in refine] == list(range(1, len(refine) + 1))
        assert all(p.best >= p.mean for p in refine)
    first_refine = [p for p in seen if p.stage == "refine" and p.objective == "crispness"]
    assert first_refine[-1].evaluations <= FAST["generations"] * FAST["swarm_size"] + 60
    assert seen[-1].evaluations == first.evaluations
    evaluations = [p.evaluations for p in seen]
    assert evaluations == sorted(evaluations) and evaluations[-1] <= seen[-1].total_evaluations


def test_messages_name_the_session_source(drive: Session) -> None:
    session = Session(None, drive.lasers, None, drive.floor_class, source="somewhere.mcap")
    robot = load_robot_config(None)
    with pytest.raises(ProblemError, match=r"^somewhere\.mcap: no wheel data"):
        build_problem(session, robot, settings_for("paper", robot))
    with pytest.raises(ProblemError, match=r"^somewhere\.mcap: no wheel data"):
        Calibrator(robot, settings_for("paper", robot)).fit(session)


def test_a_result_at_a_bound_is_warned_and_listed(drive: Session, tmp_path: Path) -> None:
    """laser1.x searched in [0.03, 0.05] m, its true value 0.0705 m above: it ends at the
    upper bound, and the calibration says so."""
    from floorcal.calib.config import parse_robot_config
    from floorcal.calib.output import write_calibration

    robot = load_robot_config(None)
    lasers = {n: {k: list(b) for k, b in bounds.items()} for n, bounds in robot.lasers.items()}
    lasers["laser1"]["x"] = [0.03, 0.05]
    data = {"odometry": {k: list(v) for k, v in robot.odometry.items()}, "lasers": lasers}
    shifted = parse_robot_config(data, "shifted robot")
    # Enough refinement to reach the bound (a few seconds).
    quick = {"generations": 10, "swarm_size": 16, "refine_evaluations": 600,
             "spread_evaluations": 0}  # fmt: skip
    settings = settings_for("default", shifted, quick)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationWarning)
        result = Calibrator(shifted, settings).fit(drive)
    assert "laser1.x" in result.at_bound
    said = [str(w.message) for w in caught if str(w.message).startswith("laser1.x = ")]
    assert len(said) == 1 and "upper bound 0.05" in said[0]
    write_calibration(result, tmp_path, truth=None)
    written = json.loads((tmp_path / "calibration.json").read_text())
    assert written["at_bound"] == result.at_bound


def test_at_bound_names_each_parameter_near_a_bound() -> None:
    from floorcal.calib.problem import ParameterSpace

    space = ParameterSpace(
        floors=("default",), lasers=("laser",),
        lower=np.array([0.09, 0.09, 2.7, 0.0, -0.2, -1.0]),
        upper=np.array([0.10, 0.10, 2.9, 0.1, 0.2, 1.0]),
    )  # fmt: skip
    x = np.array([0.09005, 0.095, 2.899, 0.05, -0.1, 0.97])
    assert space.at_bound(x) == [
        ("default.left_radius", 0.09005, "lower", 0.09),
        ("default.inv_separation", 2.899, "upper", 2.9),
    ]
