"""Output files, figures and table of a calibration (floorcal.calib.output, result_file,
map_files and figures)."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from floorcal.calib import figures, map_files, output, result_file
from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import CalibrationResult, Calibrator
from floorcal.calib.grid import probability, unpack
from floorcal.robot.calibration import Calibration
from floorcal.sim import SimConfig, simulate

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# The results, then the ROS 2 files (tests/test_ros_files.py): one diff_drive file per floor.
OUTPUTS = ["calibration.json", "calibration.yaml", "map.pgm", "map.yaml", "map.png", "mi.png",
           "lasers.launch.py", "lasers.urdf.xacro", "diff_drive_blue_rubber.yaml",
           "diff_drive_carpet1.yaml"]  # fmt: skip


@pytest.fixture(scope="module")
def calibrated() -> tuple[CalibrationResult, dict, SimConfig]:
    cfg = SimConfig.default()
    cfg.duration = 120
    session = simulate(cfg, seed=1)
    robot = load_robot_config(None)
    settings = settings_for(
        "paper", robot, {"generations": 3, "swarm_size": 12, "restarts": 2, "threads": 2}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the short drive leaves parameters unobservable
        result = Calibrator(robot, settings).fit(session)
    return result, session.truth, cfg


@pytest.fixture(scope="module")
def written(calibrated, tmp_path_factory) -> tuple[Path, list[Path]]:
    result, truth, _ = calibrated
    out = tmp_path_factory.mktemp("calib") / "out"  # does not exist yet: created
    return out, output.write_calibration(result, out, typed(truth))


def typed(truth: dict) -> Calibration:
    return Calibration.from_dict(truth, "truth")


def _numbers(entry: dict, keys: tuple[str, ...]) -> None:
    assert set(entry) == set(keys)
    assert all(type(entry[k]) is float for k in keys)


FLOOR = ("left_radius", "right_radius", "inv_separation", "separation")
LASER = ("x", "y", "yaw")


def test_json_has_the_contract_shape_and_round_trips(calibrated):
    result, truth, _ = calibrated
    data = result_file.calibration_json(result, typed(truth))
    assert json.loads(json.dumps(data, allow_nan=False)) == data
    for key in ("floors", "lasers", "map_information", "evaluations", "elapsed_s", "history"):
        assert key in data
    assert list(data["floors"]) == list(result.problem.space.floors)
    assert list(data["lasers"]) == ["laser1", "laser2"]
    for entry in data["floors"].values():
        _numbers(entry, FLOOR)
        assert entry["separation"] == pytest.approx(1.0 / entry["inv_separation"], rel=1e-12)
    for entry in data["lasers"].values():
        _numbers(entry, LASER)
    assert type(data["map_information"]) is float
    assert data["map_information"] == pytest.approx(result.map_information)
    # Two swarms of 3 x 12, then the result and the nominal point, two probes of each of
    # the 12 parameters and of each floor's translation scale (the checks of what the log
    # determines), and the result and the nominal point by the other objective.
    size, floors = result.problem.space.size, len(result.problem.space.floors)
    assert type(data["evaluations"]) is int
    assert data["evaluations"] == 2 * 3 * 12 + 2 + 2 * size + 2 * floors + 2
    assert type(data["elapsed_s"]) is float and data["elapsed_s"] > 0
    assert [h["generation"] for h in data["history"]] == [1, 2, 3]
    for h in data["history"]:
        assert {"generation", "best", "mean"} <= set(h)  # the contract's, plus stage etc.
        assert h["stage"] == "swarm" and 0 < h["map_information"] < 2  # of the reported map
        assert type(h["best"]) is float and h["mean"] <= h["best"] + 1e-12
    # The paper preset optimises I(m) of its own scans (every 100th, virtual); the reported
    # map_information is of the one defined map (every 5th scan, rays).
    assert data["objective"] == "map_information" and data["map"]["projection"] == "rays"
    assert data["history"][-1]["best"] == pytest.approx(data["objective_value"])
    assert data["history"][-1]["map_information"] == pytest.approx(data["map_information"])


def test_json_added_keys(calibrated):
    result, truth, _ = calibrated
    data = result_file.calibration_json(result, typed(truth))
    spread = data["spread"]
    for f in data["floors"]:
        _numbers(spread["floors"][f], FLOOR)
    for j in data["lasers"]:
        _numbers(spread["lasers"][j], LASER)
    assert data["settings"]["generations"] == 3 and data["settings"]["swarm_size"] == 12
    assert data["warnings"] == result.warnings and all(isinstance(w, str) for w in data["warnings"])
    grid = result.problem.grid
    assert data["grid"] == {
        "resolution": grid.resolution,
        "origin": [grid.x0, grid.y0],
        "width": grid.width,
        "height": grid.height,
    }
    assert len(data["restarts"]) == 2
    for r in data["restarts"]:
        assert set(r) == {"objective_value", "floors", "lasers"}
    assert max(r["objective_value"] for r in data["restarts"]) == pytest.approx(
        data["objective_value"]
    )


def test_json_error_against_truth(calibrated):
    result, truth, _ = calibrated
    data = result_file.calibration_json(result, typed(truth))
    err = data["error"]
    for f, entry in data["floors"].items():
        t = truth["floors"][f]
        e = err["floors"][f]
        assert e["left_radius"] == pytest.approx(entry["left_radius"] - t["left_radius"])
        assert e["inv_separation_percent"] == pytest.approx(
            100 * (entry["inv_separation"] / t["inv_separation"] - 1)
        )
        assert e["right_radius_percent"] == pytest.approx(
            100 * (entry["right_radius"] / t["right_radius"] - 1)
        )
    for j, entry in data["lasers"].items():
        for k in LASER:
            assert err["lasers"][j][k] == pytest.approx(entry[k] - truth["lasers"][j][k])
    assert "error" not in result_file.calibration_json(result)


def test_json_plain_values(calibrated):
    """numpy numbers become plain ones, non-finite floats null (JSON has no NaN)."""
    result = dataclasses.replace(
        calibrated[0], objective_value=np.float32(1.5), nominal_objective_value=np.inf,
        nominal_map_information=np.nan, evaluations=np.int64(3),
    )  # fmt: skip
    data = result_file.calibration_json(result)
    assert data["objective_value"] == 1.5 and type(data["objective_value"]) is float
    assert data["nominal"]["objective_value"] is None
    assert data["nominal"]["map_information"] is None
    assert data["evaluations"] == 3 and type(data["evaluations"]) is int
    at_bound = [d["at_bound"] for d in data["determination"].values()]
    assert at_bound and all(type(b) is bool for b in at_bound)
    json.dumps(data, allow_nan=False)


def test_error_wraps_yaw_and_skips_unknown_parameters(calibrated):
    result, _, _ = calibrated
    params = result.params
    name = next(iter(params["lasers"]))
    yaw = params["lasers"][name]["yaw"]
    truth = {"lasers": {name: {"x": 0.0, "y": 0.0, "yaw": yaw + 2 * math.pi + 0.01}}}
    err = result_file.parameter_errors(result, typed(truth))
    assert err["floors"] == {}
    assert err["lasers"][name]["yaw"] == pytest.approx(-0.01)
    truth["lasers"][name]["yaw"] = yaw - 3 * math.pi / 2  # 3 pi / 2 off: -pi / 2
    err = result_file.parameter_errors(result, typed(truth))
    assert err["lasers"][name]["yaw"] == pytest.approx(-math.pi / 2)


def test_write_returns_every_file(written):
    out, paths = written
    assert [p.name for p in paths] == OUTPUTS
    assert all(p.parent == out and p.is_file() for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUTS)  # no temporary files left
    loaded = json.loads((out / "calibration.json").read_text())
    assert "floors" in loaded and "error" in loaded


def test_pgm_size_header_and_pixels(written, calibrated):
    out, _ = written
    result, truth, cfg = calibrated
    grid = result.problem.grid
    raw = (out / "map.pgm").read_bytes()
    header = f"P5\n{grid.width} {grid.height}\n255\n".encode()
    assert raw.startswith(header) and len(raw) == len(header) + grid.cells
    image = map_files.read_pgm(out / "map.pgm")
    assert image.shape == (grid.height, grid.width) and image.dtype == np.uint8

    n_free, n_occ = unpack(result.grid_counts, grid)
    unknown = (n_free + n_occ) == 0
    assert unknown.any() and np.all(image[::-1][unknown] == 205)
    p = probability(n_free, n_occ)
    expected = np.rint((1 - p) * 255)
    assert np.array_equal(image[::-1][~unknown], expected[~unknown])

    def pixel(x: float, y: float) -> int:
        col = int((x - grid.x0) / grid.resolution)
        row = grid.height - 1 - int((y - grid.y0) / grid.resolution)  # top row = highest y
        return int(image[row, col])

    # Where the robot stood at a scan, the beams start: free, bright.
    scan_pixels = [pixel(x, y) for x, y, _ in result.scan_poses]
    assert np.median(scan_pixels) > 240

    # The true walls, in the odometry frame (the robot starts at the origin), are dark.
    start = truth["start_pose"]
    c, s = math.cos(start["yaw"]), math.sin(start["yaw"])
    segments = cfg.world.segments
    t = np.linspace(0.05, 0.95, 25)
    wx = (segments[:, None, 0] + t * (segments[:, None, 2] - segments[:, None, 0])).ravel()
    wy = (segments[:, None, 1] + t * (segments[:, None, 3] - segments[:, None, 1])).ravel()
    mx = c * (wx - start["x"]) + s * (wy - start["y"])
    my = -s * (wx - start["x"]) + c * (wy - start["y"])
    darkest = []
    for x, y in zip(mx, my, strict=True):
        col = int((x - grid.x0) / grid.resolution)
        row = grid.height - 1 - int((y - grid.y0) / grid.resolution)
        patch = image[max(row - 3, 0) : row + 4, max(col - 3, 0) : col + 4]  # +-7.5 cm
        if np.any(patch != 205):  # the wall was seen here
            darkest.append(int(patch[patch != 205].min()))
    assert len(darkest) > 100
    darkest = np.array(darkest)
    assert np.median(darkest) < 30  # most seen walls are near black: p close to 1
    assert np.mean(darkest < 128) > 0.8  # and rarely less likely occupied than free


def test_map_yaml_matches_the_grid(written, calibrated):
    out, _ = written
    grid = calibrated[0].problem.grid
    meta = yaml.safe_load((out / "map.yaml").read_text())
    assert meta == map_files.read_map_yaml(out / "map.yaml")
    assert meta["image"] == "map.pgm" and (out / meta["image"]).is_file()
    assert meta["resolution"] == grid.resolution
    assert meta["origin"] == pytest.approx([grid.x0, grid.y0, 0.0], abs=1e-9)  # rounded
    assert meta["negate"] == 0 and meta["mode"] == "trinary"
    assert meta["occupied_thresh"] == 0.65 and meta["free_thresh"] == 0.196
    # 205 is unknown under map_server's thresholds: neither free nor occupied.
    occ = (255 - 205) / 255
    assert not occ < meta["free_thresh"] and not occ > meta["occupied_thresh"]


def test_ros_yaml_transforms_and_wheels(written, calibrated):
    out, _ = written
    result = calibrated[0]
    data = yaml.safe_load((out / "calibration.yaml").read_text())
    transforms = data["static_transforms"]
    assert [t["child_frame_id"] for t in transforms] == list(result.params["lasers"])
    for t in transforms:
        pose = result.params["lasers"][t["child_frame_id"]]
        assert t["frame_id"] == "base_link"
        assert t["translation"] == {"x": pose["x"], "y": pose["y"], "z": 0.0}
        q = t["rotation"]
        assert math.hypot(q["x"], q["y"], q["z"], q["w"]) == pytest.approx(1.0, abs=1e-12)
        assert q["x"] == 0.0 and q["y"] == 0.0
        assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(pose["yaw"], abs=1e-12)
        assert t["yaw"] == pose["yaw"]
        words = t["command"].split()
        assert words[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
        args = dict(zip(words[4::2], words[5::2], strict=True))
        assert float(args["--x"]) == pytest.approx(pose["x"], abs=1e-6)
        assert float(args["--y"]) == pytest.approx(pose["y"], abs=1e-6)
        assert float(args["--yaw"]) == pytest.approx(pose["yaw"], abs=1e-6)
        assert args["--z"] == args["--pitch"] == args["--roll"] == "0"
        assert args["--frame-id"] == "base_link"
        assert args["--child-frame-id"] == t["child_frame_id"]
    assert data["wheels"] == result.params["floors"]


def test_pngs_are_valid(written):
    out, _ = written
    for name in ("map.png", "mi.png"):
        raw = (out / name).read_bytes()
        assert raw.startswith(PNG_MAGIC)
        assert 10_000 < len(raw) < 2_000_000
        width, height = int.from_bytes(raw[16:20], "big"), int.from_bytes(raw[20:24], "big")
        assert (width, height) == (960, 720)  # 8 x 6 in at 120 dpi


def test_write_into_a_file_fails_cleanly(calibrated, tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    with pytest.raises(output.OutputError, match="not_a_dir"):
        output.write_calibration(calibrated[0], blocker)
    assert blocker.read_text() == "x"
    assert [p.name for p in tmp_path.iterdir()] == ["not_a_dir"]


def test_failure_mid_write_leaves_no_partial_file(calibrated, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "map.pgm").write_bytes(b"old")
    import floorcal.atomic as atomic

    real_fsync = atomic.os.fsync
    calls = []

    def failing_fsync(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 3:  # map.pgm, after its bytes went to the temporary file
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", failing_fsync)
    with pytest.raises(output.OutputError, match=r"map\.pgm.*No space"):
        output.write_calibration(calibrated[0], out)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["calibration.json", "calibration.yaml", "map.pgm"]  # no temporary file
    assert (out / "map.pgm").read_bytes() == b"old"  # the old file is untouched
    json.loads((out / "calibration.json").read_text())  # the ones before are complete


def test_parameter_table_rows(calibrated):
    result, truth, _ = calibrated
    space = result.problem.space
    plain = result_file.parameter_table(result)
    assert plain.row_count == space.size + len(space.floors)
    assert [c.header for c in plain.columns] == ["parameter", "value", "±"]
    table = result_file.parameter_table(result, typed(truth))
    assert table.row_count == space.size + len(space.floors)
    assert [c.header for c in table.columns][-2:] == ["true", "error"]
    names = list(table.columns[0].cells)
    symbols = {f"{f}.{s}" for f in space.floors for s in ("Rl", "Rr", "l", "B")}
    symbols |= {f"{j}.{k}" for j in space.lasers for k in ("x", "y", "yaw")}
    assert set(names) == symbols
    errors = dict(zip(names, table.columns[-1].cells, strict=True))
    floor = space.floors[0]
    assert errors[f"{floor}.Rl"].endswith(" %")
    assert errors[f"{floor}.B"].endswith(" %")
    # A parameter the log does not determine shows that instead of a spread.
    keys = {"Rl": "left_radius", "Rr": "right_radius", "l": "inv_separation",
            "B": "inv_separation", "x": "x", "y": "y", "yaw": "yaw"}  # fmt: skip
    for name, cell in zip(names, table.columns[2].cells, strict=True):
        owner, symbol = name.rsplit(".", 1)
        if f"{owner}.{keys[symbol]}" in result.undetermined:
            assert cell.startswith("not determined ("), (name, cell)
        else:
            assert cell.endswith((" %", " mm", " deg")), (name, cell)
    assert errors["laser1.x"].endswith(" mm") and errors["laser1.yaw"].endswith(" deg")
    laser_x = result.params["lasers"]["laser1"]["x"] - truth["lasers"]["laser1"]["x"]
    assert float(errors["laser1.x"].split()[0]) == pytest.approx(1000 * laser_x, abs=0.01)


def test_table_without_some_truth(calibrated):
    result, truth, _ = calibrated
    space = result.problem.space
    partial = {"lasers": {"laser1": truth["lasers"]["laser1"]}}  # no floors, no laser2
    table = result_file.parameter_table(result, typed(partial))
    assert table.row_count == space.size + len(space.floors)
    cells = dict(zip(table.columns[0].cells, table.columns[-1].cells, strict=True))
    assert cells["laser2.x"] == "-" and cells[f"{space.floors[0]}.B"] == "-"
    assert cells["laser1.y"].endswith(" mm")


def test_floor_paths_split_at_floor_changes():
    traj = np.arange(14, dtype=float).reshape(7, 2)  # 7 samples, 6 intervals
    floor_of = np.array([0, 0, 1, 1, 0, 0])
    paths = figures.floor_paths(traj, floor_of, 3)
    first = paths[0][~np.isnan(paths[0][:, 0])]
    assert np.array_equal(first, traj[[0, 1, 2, 4, 5, 6]])  # two runs: samples 0-2 and 4-6
    assert np.isnan(paths[0][3]).all()  # a break between the runs
    assert np.array_equal(paths[1][:3], traj[2:5])
    assert len(paths[2]) == 0


# --- figures: what they say ---------------------------------------------------------------------


def _legend_texts(fig) -> list[str]:
    """Every legend entry anywhere in ``fig``: its own, its subfigures' and its axes'."""
    legends = list(fig.legends)
    for sub in getattr(fig, "subfigs", []):
        legends += sub.legends
    legends += [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


def _dense(result: CalibrationResult, n: int) -> CalibrationResult:
    """``result`` with ``n`` scan poses spread over its trajectory, as a map of every scan has."""
    traj = np.asarray(result.trajectory)
    at = np.linspace(0, len(traj) - 1, n).round().astype(int)
    return dataclasses.replace(result, scan_poses=traj[at])


def test_map_figure_axes_title_and_legend(calibrated):
    result = calibrated[0]
    fig = figures.map_figure(result)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    n = len(result.scan_poses)
    assert ax.get_title() == (
        f"Map of {n} scans with these parameters: I(m) = {result.map_information:.4f} bits/cell"
    )
    texts = _legend_texts(fig)
    floors = [f"floor {f}" for f in result.problem.space.floors]
    assert texts[: len(floors)] == floors  # the test drive crosses every floor
    assert texts[len(floors)].startswith(f"scan poses ({n}")
    assert texts[len(floors) + 1 :] == ["start", "end"]
    assert not any(t.startswith("_") for t in texts)
    # The floor colours are the trajectory's and stay under the pose marks, which are small.
    by_label = {line.get_label(): line for line in ax.get_lines()}
    colours = figures.floor_colours(len(floors))
    for label, colour in zip(floors, colours, strict=True):
        assert by_label[label].get_color() == colour
    poses = by_label[texts[len(floors)]]
    assert poses.get_markersize() <= 3 and poses.get_linestyle() == "None"
    assert all(by_label[f].get_zorder() < poses.get_zorder() for f in floors)
    assert np.allclose(by_label["start"].get_xydata()[0], result.trajectory[0, :2])
    assert np.allclose(by_label["end"].get_xydata()[0], result.trajectory[-1, :2])


def test_map_figure_stays_clean_with_thousands_of_scans(calibrated):
    dense = _dense(calibrated[0], 5000)
    fig = figures.map_figure(dense)
    (ax,) = fig.axes
    (poses,) = [line for line in ax.get_lines() if line.get_label().startswith("scan poses")]
    assert poses.get_label().startswith("scan poses (5000; a mark per ")
    assert len(poses.get_xydata()) < 300  # a trajectory-coloured line, not a band of marks
    assert "Map of 5000 scans" in ax.get_title()
    assert figures.png_bytes(fig).startswith(PNG_MAGIC)


def test_spaced_poses_one_mark_per_spacing_of_path():
    line = np.column_stack([np.arange(0, 10.001, 0.01), np.zeros(1001), np.zeros(1001)])
    stop = np.repeat(line[-1:], 500, axis=0)  # standing still (or spinning) at the end
    shown = figures.spaced_poses(np.concatenate([line, stop]), 0.5)
    assert np.allclose(shown[:, 0], np.arange(0, 10.001, 0.5))
    assert len(figures.spaced_poses(line[:1], 0.5)) == 1


def _panels(fig):
    top, bottom = fig.subfigs
    (info,) = [ax for ax in bottom.axes if ax.get_ylabel()]
    return top, [ax for ax in top.axes if ax.get_title()], info


def test_information_figure_paper_preset(calibrated):
    result = calibrated[0]  # the paper's preset: I(m) optimised by the swarm, two restarts
    fig = figures.information_figure(result)
    top, stages, info = _panels(fig)
    assert top.get_suptitle() == "Optimised objective: Map Information I(m), per stage"
    assert top.get_supxlabel() == "objective evaluations"
    assert [ax.get_title() for ax in stages] == ["swarm (SPSO-2011)"]
    assert stages[0].get_ylabel() == "I(m) (bits/cell)"
    best, mean = stages[0].get_lines()
    evaluations = [h["evaluations"] for h in result.history]
    assert list(best.get_xdata()) == evaluations
    assert list(best.get_ydata()) == [h["best"] for h in result.history]
    assert list(mean.get_ydata()) == [h["mean"] for h in result.history]
    assert info.get_title() == (
        "I(m) of the best parameters so far, best of 2 restarts: "
        f"final {result.map_information:.4f} bits/cell"
    )
    assert info.get_xlabel() == "objective evaluations"
    (curve,) = info.get_lines()  # one stage: no boundary lines
    assert list(curve.get_ydata()) == [h["map_information"] for h in result.history]
    # Both axes end at the run's last evaluation (the checks after the swarm included).
    assert stages[-1].get_xlim()[1] == info.get_xlim()[1] == result.evaluations
    assert _legend_texts(fig) == ["best so far", "mean of each generation"]


def _history(stage: str, start: int, n: int, step: int, level: float) -> list[dict]:
    return [{"generation": k + 1, "stage": stage, "best": level + k, "mean": level + k - 1,
             "evaluations": start + (k + 1) * step, "map_information": 0.5 + 0.01 * k}
            for k in range(n)]  # fmt: skip


def test_information_figure_any_stages_and_crispness(calibrated):
    result = calibrated[0]
    history = (
        _history("swarm", 0, 5, 40, 4.0)
        + _history("refine", 200, 8, 10, 100.0)
        + _history("spread", 280, 3, 10, 50.0)
        + _history("polish", 310, 1, 5, 1.0)
    )
    history[6]["mean"] = -math.inf  # a population without a valid map: a gap, not a crash
    crisp = dataclasses.replace(
        result, history=history, restarts_f=result.restarts_f[:1],
        settings=dataclasses.replace(result.settings, objective="crispness"),
    )  # fmt: skip
    fig = figures.information_figure(crisp)
    top, stages, info = _panels(fig)
    assert top.get_suptitle() == (
        "Optimised objective: crispness, per stage (each stage scores its own scans: "
        "its own y scale)"
    )
    assert [ax.get_title() for ax in stages] == [
        "swarm (SPSO-2011)", "refine (CMA-ES)", "spread (CMA-ES, half the stretches left out)",
        "polish",
    ]  # fmt: skip
    assert stages[0].get_ylabel() == "crispness"
    refine_best = stages[1].get_lines()[0]
    assert list(refine_best.get_xdata()) == [210 + 10 * k for k in range(8)]
    assert stages[1].get_ylim()[0] > 90  # its own scale, not the swarm's
    assert "not optimised, so it need not rise" in info.get_title()
    assert "restarts" not in info.get_title()
    # The boundaries: halfway between one stage's last entry and the next one's first.
    edges = [line.get_xdata()[0] for line in info.get_lines() if line.get_linestyle() == ":"]
    assert edges == [205.0, 285.0, 312.5]
    (names,) = info.child_axes
    assert [t.get_text().strip() for t in names.get_xticklabels()] == [
        "swarm", "refine", "spread", "polish"
    ]  # fmt: skip
    texts = _legend_texts(fig)
    assert texts == ["best so far", "mean of each generation"]
    assert not any(t.startswith("_") for t in texts)
    assert figures.png_bytes(fig).startswith(PNG_MAGIC)


def test_information_figure_without_history(calibrated):
    fixed = dataclasses.replace(calibrated[0], history=[])  # as evaluate_params gives
    fig = figures.information_figure(fixed)
    _, bottom = fig.subfigs
    words = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert words == ["no optimisation: the parameters were evaluated as given"] * 2
    (info,) = bottom.axes
    assert info.get_title() == f"I(m) of the parameters: {fixed.map_information:.4f} bits/cell"
    assert _legend_texts(fig) == []
    assert figures.png_bytes(fig).startswith(PNG_MAGIC)


def test_information_figure_covers_the_spread_and_the_checks():
    """mi.png's evaluation axis ends at the run's evaluations: the spread's half-samples
    (each a line of its own) and the checks after them are on it."""
    cfg = SimConfig.default()
    cfg.duration = 120
    session = simulate(cfg, seed=1)
    robot = load_robot_config(None)
    settings = settings_for("default", robot, {
        "generations": 3, "swarm_size": 12, "threads": 2, "refine_evaluations": 40,
        "spread_evaluations": 30, "spread_blocks": 2,
    })  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the short drive leaves parameters unobservable
        result = Calibrator(robot, settings).fit(session)
    assert settings.jackknife
    spread = [h for h in result.history if h["stage"] == "spread"]
    assert [h["stage"] for h in result.history][-len(spread):] == ["spread"] * len(spread)
    assert {h["half_sample"] for h in spread} == {1, 2}  # 2 blocks: two half-samples
    assert all(h["map_information"] is None for h in spread)
    assert [h["generation"] for h in result.history] == list(range(1, len(result.history) + 1))
    assert spread[-1]["evaluations"] < result.evaluations  # the checks come after it
    fig = figures.information_figure(result)
    _, stages, info = _panels(fig)
    assert [ax.get_title() for ax in stages] == [
        "swarm (SPSO-2011)", "refine (CMA-ES)", "spread (CMA-ES, half the stretches left out)",
    ]  # fmt: skip
    assert stages[-1].get_xlim()[1] == result.evaluations
    assert info.get_xlim()[1] == result.evaluations
    best = stages[-1].get_lines()[0]
    x = np.asarray(best.get_xdata(), dtype=float)
    assert np.isnan(x).sum() == 1  # a break between the two half-samples
    assert list(x[~np.isnan(x)]) == [h["evaluations"] for h in spread]
    data = result_file.calibration_json(result)
    assert data["history"] == result.history  # calibration.json keeps the spread's entries
