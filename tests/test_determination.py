"""What the log determines: windows, the block jackknife, undetermined parameters, the
nominal parameters, scan minimums and parameters fixed by the config."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from floorcal.calib.config import ConfigError, load_robot_config, parse_robot_config, settings_for
from floorcal.calib.covariance import widened
from floorcal.calib.crispness import CrispnessObjective
from floorcal.calib.engine import FLAT_DROP, UNDETERMINED_FRACTION, Calibrator, Determination
from floorcal.calib.jackknife import PEAK_SPREADS, SPREAD_SIGMA, parameter_spread
from floorcal.calib.problem import CalibrationWarning, build_problem, scan_step_for
from floorcal.calib.result_file import calibration_json
from floorcal.calib.stage import Run, StageResult
from floorcal.log.session import Session, WheelData
from floorcal.sim import SimConfig, simulate

# One objective (the default's `auto` runs two; tests/test_default_choices.py covers that).
QUICK = {"generations": 4, "swarm_size": 10, "refine_evaluations": 60, "spread_evaluations": 30,
         "objective": "crispness"}  # fmt: skip


@pytest.fixture(scope="module")
def drive() -> Session:
    config = SimConfig.default()
    config.duration = 90.0
    return simulate(config, seed=5)


def _robot_data() -> dict:
    robot = load_robot_config(None)
    return {
        "odometry": {k: list(v) for k, v in robot.odometry.items()},
        "lasers": {n: {k: list(b) for k, b in p.items()} for n, p in robot.lasers.items()},
    }


def _fit(session: Session, data: dict | None = None, **overrides: object):
    config = parse_robot_config(data, "test robot") if data else load_robot_config(None)
    settings = settings_for("default", config, {**QUICK, **overrides})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationWarning)
        result = Calibrator(config, settings).fit(session)
    return result, [str(w.message) for w in caught]


def test_windows_hold_the_turning_asked_for_and_cover_the_drive_twice(drive: Session) -> None:
    config = load_robot_config(None)
    problem = build_problem(drive, config, settings_for("default", config, {"scan_step": 5}))
    n = len(problem.scans)
    assert np.all(np.diff(problem.scans.stamp) >= 0)  # windows are ranges of time order
    start, end = problem.windows(0.0)
    assert start.tolist() == [0] and end.tolist() == [n]
    turned = problem.turning_at_scans()
    start, end = problem.windows(4.0)
    assert len(start) > 3 and start[0] == 0 and end[-1] == n
    inside = np.zeros(n, dtype=int)
    for a, b in zip(start, end, strict=True):
        inside[a:b] += 1
        if b < n:  # each window but the last turns about 4 rad (one scan's turn of slack)
            assert 3.5 < turned[b - 1] - turned[a] <= 4.0
    assert inside.min() >= 1 and np.mean(inside == 2) > 0.7  # halves overlap
    # A window wider than the whole drive's turning is the whole drive.
    start, end = problem.windows(10 * float(turned[-1]))
    assert start.tolist() == [0] and end.tolist() == [n]


def test_windowed_crispness_sums_the_windows_own_crispness(drive: Session) -> None:
    """Each window's sums, which the kernel builds from its two halves (their own
    densities and the one between them), are those of the window's scans on their own;
    the windowed value is their point-weighted mean."""
    config = load_robot_config(None)
    settings = settings_for("default", config, {"scan_step": 20, "window_turn": 4.0})
    problem = build_problem(drive, config, settings)
    x = problem.space.midpoint
    windowed = CrispnessObjective(problem)
    sums = windowed.window_sums(x)[0]
    assert windowed.windows > 3
    alone = replace(problem, settings=replace(problem.settings, window_turn=0.0))
    scans = np.arange(len(problem.scans))
    for w, (first, stop) in enumerate(zip(windowed.window_start, windowed.window_end,
                                          strict=True)):  # fmt: skip
        part = alone.leave_out((scans < first) | (scans >= stop))
        own = CrispnessObjective(part).window_sums(x)[0]
        assert own.shape == (1, 2)
        assert sums[w, 1] == own[0, 1] > 0
        assert sums[w, 0] == pytest.approx(own[0, 0], rel=1e-6)
    assert windowed(x)[0] == pytest.approx(sums[:, 0].sum() / sums[:, 1].sum(), rel=1e-12)


def test_leaving_out_a_block_keeps_the_other_scans(drive: Session) -> None:
    config = load_robot_config(None)
    problem = build_problem(drive, config, settings_for("default", config, {"scan_step": 10}))
    blocks = problem.time_blocks(4)
    assert sum(int(b.sum()) for b in blocks) == len(problem.scans)
    assert all(abs(int(b.sum()) - len(problem.scans) / 4) <= 1 for b in blocks)
    rest = problem.leave_out(blocks[1])
    sc = rest.scans
    assert len(sc) == len(problem.scans) - int(blocks[1].sum())
    assert np.array_equal(sc.stamp, problem.scans.stamp[~blocks[1]])
    assert sc.offsets[-1] == sc.ranges.size
    kept = np.flatnonzero(~blocks[1])
    k = kept[3]
    beams = slice(problem.scans.offsets[k], problem.scans.offsets[k + 1])
    assert np.array_equal(sc.ranges[sc.offsets[3] : sc.offsets[4]], problem.scans.ranges[beams])
    assert sc.group.min() == 0 and np.all(np.diff(np.unique(sc.group)) == 1)


def _one_run(size: int) -> list[Run]:
    u = np.full(size, 0.5)
    return [Run(StageResult(u, 0.0, 0, []), np.zeros((2, size)), StageResult(u, 0.0, 0, []))]


def test_the_jackknife_refines_on_balanced_half_samples(drive: Session) -> None:
    """With the refinements replaced by known half-sample estimates t_s, the spread is
    sqrt(mean_s (t_s - mean t)^2); each refinement is of the scans of four of the eight
    stretches, every stretch kept in half of the half-samples, every pair of stretches
    together in a quarter of them (balanced repeated replication), each half-sample
    with its complement."""
    config = load_robot_config(None)
    settings = settings_for("default", config, {**QUICK, "spread_blocks": 8})
    problem = Calibrator(config, settings).prepare(drive).refinement()
    space = problem.space
    t = np.random.default_rng(3).uniform(0.4, 0.6, (14, space.size))
    blocks = problem.time_blocks(8)
    kept: list[list[bool]] = []

    def known(space_, objective, u0, evaluations, seed, sigma, **options):
        stamps = objective.problem.scans.stamp
        keep = [bool(np.isin(problem.scans.stamp[b], stamps).all()) for b in blocks]
        assert np.array_equal(stamps, problem.scans.stamp[np.any(
            [b for b, k in zip(blocks, keep, strict=True) if k], axis=0)])  # fmt: skip
        assert evaluations == settings.spread_evaluations
        assert sigma == settings.refine_sigma * SPREAD_SIGMA
        assert options["stage"] == "spread" and not options["until_stalled"]
        assert options["shape"] is None  # the run's refinement ended without one
        kept.append(keep)
        return StageResult(t[len(kept) - 1], 0.0, evaluations, [])

    u = np.full(space.size, 0.5)
    spread = parameter_spread(problem, _one_run(space.size), space.from_unit(u), settings,
                              refine=known)  # fmt: skip
    x = space.from_unit(t)
    assert np.allclose(spread, np.sqrt(((x - x.mean(axis=0)) ** 2).mean(axis=0)))
    halves = np.array(kept)
    assert halves.shape == (14, 8)
    assert np.all(halves.sum(axis=1) == 4)
    assert np.all(halves.sum(axis=0) == 7)
    together = halves.T.astype(int) @ halves.astype(int)
    assert np.all(together[~np.eye(8, dtype=bool)] == 3)
    rows = {tuple(r) for r in halves}
    assert len(rows) == 14 and all(tuple(~np.array(r)) in rows for r in rows)


def test_restarts_add_their_variance_to_the_jackknife(drive: Session) -> None:
    """With restarts, the spread is sqrt(jackknife of the best run^2 + the restarts'
    variance), or their span squared when they ended on different peaks: where the
    optimiser lands is part of the uncertainty. The jackknife
    starts from the result with the best run's last search shape, widened."""
    config = load_robot_config(None)
    settings = settings_for("default", config, {**QUICK, "restarts": 3})
    problem = Calibrator(config, settings).prepare(drive).refinement()
    space = problem.space
    size = space.size
    us = np.random.default_rng(4).uniform(0.3, 0.7, (3, size))
    values = [1.0, 3.0, 2.0]  # the second run is the best
    shapes = [np.eye(size) * k for k in (1.0, 2.0, 3.0)]
    shapes[1][0, 1] = shapes[1][1, 0] = 0.5
    runs = [Run(StageResult(u, v, 0, []), us, StageResult(u, v, 0, [], shape))
            for u, v, shape in zip(us, values, shapes, strict=True)]  # fmt: skip
    t = np.random.default_rng(5).uniform(0.4, 0.6, (14, size))
    calls = 0

    def known(space_, objective, u0, evaluations, seed, sigma, **options):
        nonlocal calls
        np.testing.assert_allclose(u0, space.to_unit(space.from_unit(us[1])))
        np.testing.assert_allclose(options["shape"], widened(shapes[1]))
        calls += 1
        return StageResult(t[calls - 1], 0.0, evaluations, [])

    spread = parameter_spread(problem, runs, space.from_unit(us[1]), settings, refine=known)
    x = space.from_unit(t)
    jackknife = np.sqrt(((x - x.mean(axis=0)) ** 2).mean(axis=0))
    ends = space.from_unit(us)
    between = ends.std(axis=0, ddof=1)
    # Restarts further apart than PEAK_SPREADS jackknife spreads are on different peaks:
    # their whole span counts.
    span = np.ptp(ends, axis=0)
    between = np.where(span > PEAK_SPREADS * jackknife, span, between)
    assert calls == 14
    np.testing.assert_allclose(spread, np.sqrt(jackknife**2 + between**2))

    # Restarts that end close together (well within the jackknife's spread) add their
    # standard deviation only.
    near = 0.5 + 0.01 * (us - 0.5)
    runs = [Run(StageResult(u, v, 0, []), near, StageResult(u, v, 0, [], shape))
            for u, v, shape in zip(near, values, shapes, strict=True)]  # fmt: skip
    calls = 0
    us = near
    spread = parameter_spread(problem, runs, space.from_unit(near[1]), settings, refine=known)
    between = space.from_unit(near).std(axis=0, ddof=1)
    assert np.all(np.ptp(space.from_unit(near), axis=0) < PEAK_SPREADS * jackknife)
    np.testing.assert_allclose(spread, np.sqrt(jackknife**2 + between**2))


def test_determination_rules() -> None:
    assert Determination(0.05, 0.01, False).determined
    spread = Determination(2 * UNDETERMINED_FRACTION, 0.01, False)
    assert not spread.determined and "spread" in spread.reasons()[0]
    flat = Determination(0.01, FLAT_DROP / 10, False)
    assert not flat.determined and "falls by only" in flat.reasons()[0]
    bound = Determination(0.01, 0.01, True)
    assert not bound.determined and bound.reasons() == []  # the bound has its own warning


def test_wheels_of_a_drive_that_never_moves_are_not_determined(drive: Session) -> None:
    """Encoders stuck at zero: the wheel parameters change nothing (the objective is flat
    along them)."""
    stuck = WheelData(drive.wheels.stamps, np.zeros_like(drive.wheels.position))
    parked = Session(wheels=stuck, lasers=drive.lasers, floor_class=None, info={})
    result, said = _fit(parked)
    wheels = [n for n in result.problem.space.names if n.startswith("default.")]
    assert set(wheels) <= set(result.undetermined)
    assert any(m.startswith("default.left_radius is not determined") and "falls by only" in m
               for m in said)  # fmt: skip
    data = calibration_json(result)
    assert data["undetermined"] == result.undetermined
    assert data["determination"]["default.left_radius"]["objective_drop"] == 0.0


def test_a_parameter_at_its_bound_is_listed_as_undetermined(drive: Session) -> None:
    data = _robot_data()
    data["lasers"]["laser1"]["x"] = [0.03, 0.05]  # the truth, 0.0705 m, lies above
    result, _ = _fit(drive, data, generations=10, swarm_size=16, refine_evaluations=600)
    assert "laser1.x" in result.at_bound and "laser1.x" in result.undetermined
    from rich.console import Console

    from floorcal.calib.result_file import parameter_table

    console = Console(record=True, width=200)
    console.print(parameter_table(result))
    row = next(line for line in console.export_text().splitlines() if "laser1.x" in line)
    assert "not determined (at a bound)" in row


def test_a_parameter_fixed_by_the_config_is_neither_at_bound_nor_undetermined(
    drive: Session,
) -> None:
    """min = max fixes a parameter: the calibration runs (the jackknife and the unit cube
    used to divide by the zero width) and leaves it where it is."""
    data = _robot_data()
    data["lasers"]["laser2"]["yaw"] = [2.2913, 2.2913]
    result, said = _fit(drive, data)
    k = result.problem.space.names.index("laser2.yaw")
    assert result.x[k] == 2.2913 and result.spread[k] == 0.0
    assert "laser2.yaw" not in result.at_bound + result.undetermined
    assert np.all(np.isfinite(result.spread))
    assert result.fixed == ["laser2.yaw"] and not result.determination["laser2.yaw"].determined
    assert np.all(result.restarts_x[:, k] == 2.2913)
    assert not any("laser2.yaw" in m for m in said)


def test_a_fixed_parameter_is_not_searched(drive: Session) -> None:
    """min = max takes the parameter out of the search: the swarm and CMA-ES get the unit
    cube of the other parameters (every vector the objective sees still carries it at its
    value), and the checks do not probe it."""
    from floorcal.calib import engine

    data = _robot_data()
    data["odometry"]["left_radius"] = [0.0955, 0.0955]  # both floors' Rl
    data["lasers"]["laser2"]["yaw"] = [2.2913, 2.2913]
    config = parse_robot_config(data, "test robot")
    settings = settings_for("default", config, QUICK)
    sizes: list[int] = []
    seen: list[np.ndarray] = []
    search = engine.swarm_search

    def spy(space, objective, *args, **kwargs):
        sizes.append(space.size)

        def watched(xs):
            seen.append(np.array(xs))
            return objective(xs)

        return search(space, watched, *args, **kwargs)

    progress = []
    engine.swarm_search = spy
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationWarning)
            result = Calibrator(config, settings, progress=progress.append).fit(drive)
    finally:
        engine.swarm_search = search
    space = result.problem.space
    fixed = [space.names.index(n) for n in ("carpet1.left_radius", "blue_rubber.left_radius",
                                            "laser2.yaw")]  # fmt: skip
    assert sizes == [space.size - 3] and space.free.size == space.size - 3
    xs = np.concatenate(seen)
    assert xs.shape[1] == space.size and np.all(xs[:, fixed] == [0.0955, 0.0955, 2.2913])
    assert result.fixed == [space.names[i] for i in fixed]
    # Planned and counted: no probes of the fixed parameters in the checks.
    swarm = QUICK["generations"] * QUICK["swarm_size"]
    # The checks: the result and the nominal, two probes of each searched parameter and of
    # each floor's scale, the result and the nominal by the other objective.
    planned = swarm + QUICK["refine_evaluations"] + 14 * QUICK["spread_evaluations"] + 2 + 2 * (
        space.size - 3) + 2 * len(space.floors) + 2  # fmt: skip
    assert progress[-1].total_evaluations == planned
    assert result.evaluations <= planned


def test_fixed_parameters_in_the_table_and_calibration_json(drive: Session) -> None:
    """A fixed parameter shows "fixed" where the others show their ±, is listed in
    calibration.json's ``fixed``, neither determined nor undetermined, its spread 0 and its
    determination flagged ``fixed`` (and every key the file had before is still there)."""
    from rich.console import Console

    from floorcal.calib.result_file import parameter_table

    data = _robot_data()
    data["odometry"]["inv_separation"] = [2.79, 2.79]
    data["lasers"]["laser1"]["x"] = [0.0705, 0.0705]
    result, _ = _fit(drive, data)
    console = Console(record=True, width=200)
    console.print(parameter_table(result))
    rows = {line.split()[1]: line for line in console.export_text().splitlines()
            if line.startswith("│")}  # fmt: skip
    for name in ("carpet1.l", "carpet1.B", "blue_rubber.l", "blue_rubber.B", "laser1.x"):
        assert rows[name].split("│")[3].strip() == "fixed", rows[name]
    for name in ("carpet1.Rl", "laser1.y", "laser2.yaw"):
        assert "fixed" not in rows[name]
    out = json.loads(json.dumps(calibration_json(result), allow_nan=False))
    names = ["carpet1.inv_separation", "blue_rubber.inv_separation", "laser1.x"]
    assert out["fixed"] == names
    assert not set(names) & set(out["undetermined"])
    for name in names:
        assert out["determination"][name]["fixed"] is True
        assert out["determination"][name]["spread_fraction"] is None
    assert out["determination"]["laser1.y"]["fixed"] is False
    assert out["spread"]["floors"]["carpet1"]["inv_separation"] == 0.0
    assert out["spread"]["floors"]["carpet1"]["separation"] == 0.0
    assert out["spread"]["lasers"]["laser1"]["x"] == 0.0
    assert out["floors"]["carpet1"]["inv_separation"] == 2.79
    assert out["interrupted"] is False and out["interrupted_stage"] is None
    for key in ("floors", "lasers", "map_information", "evaluations", "elapsed_s",
                "stage_seconds", "history", "objective", "spread", "settings", "warnings",
                "at_bound", "undetermined", "determination", "objective_value", "map",
                "nominal", "grid", "restarts"):  # fmt: skip
        assert key in out, key


def test_one_free_parameter_calibrates(drive: Session) -> None:
    """Everything fixed but laser1.yaw: a one-dimensional swarm, CMA-ES and jackknife."""
    data = _robot_data()
    truth = {"x": 0.0705, "y": -0.1385, "yaw": -0.7954}
    data["odometry"] = {"left_radius": [0.0945, 0.0945], "right_radius": [0.0955, 0.0955],
                        "inv_separation": [2.80, 2.80]}  # fmt: skip
    data["lasers"]["laser1"].update(x=[truth["x"]] * 2, y=[truth["y"]] * 2)
    data["lasers"]["laser2"] = {"x": [-0.2, -0.2], "y": [0.135, 0.135], "yaw": [2.29, 2.29]}
    result, _ = _fit(drive, data)
    assert result.problem.space.free.names == ["laser1.yaw"]
    assert len(result.fixed) == result.problem.space.size - 1
    k = result.problem.space.names.index("laser1.yaw")
    assert -0.8154 <= result.x[k] <= -0.7754 and 0 < result.spread[k] < 0.04


def test_every_parameter_fixed_is_refused(drive: Session, tmp_path: Path) -> None:
    """Nothing to calibrate: one line pointing to floorcal evaluate, before the log is read
    (the config fixes everything), or once its floors are known (their overrides do)."""
    from floorcal.cli.main import main

    data = _robot_data()
    for section in (data["odometry"], *data["lasers"].values()):
        for key, (lo, _) in section.items():
            section[key] = [lo, lo]
    path = tmp_path / "fixed.yaml"
    path.write_text(json.dumps(data))
    r = subprocess.run([sys.executable, "-m", "floorcal.cli.main", "calibrate",
                        str(tmp_path / "not_read.mcap"), "--config", str(path), "--out",
                        str(tmp_path / "out"), "--quiet"],
                       capture_output=True, text=True, check=False)  # fmt: skip
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "every parameter is fixed (min = max)" in r.stderr
    assert f"floorcal evaluate {tmp_path / 'not_read.mcap'} --params" in r.stderr
    assert not (tmp_path / "out").exists()
    assert main(["calibrate", "x.mcap", "--config", str(path), "--out", str(tmp_path)]) == 1

    # The shared bounds are free, but both of the log's floors fix all three.
    data["odometry"]["left_radius"] = [0.093, 0.099]
    data["floors"] = {f: {"left_radius": [0.0945, 0.0945]} for f in ("carpet1", "blue_rubber")}
    config = parse_robot_config(data, "test robot")
    assert not config.all_fixed()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        with pytest.raises(ConfigError, match=r"every parameter is fixed .* floorcal evaluate"):
            Calibrator(config, settings_for("default", config, QUICK)).fit(drive)


def test_nominal_parameters_from_the_config(drive: Session, tmp_path: Path) -> None:
    data = _robot_data()
    data["nominal"] = {"odometry": {"left_radius": 0.0955},
                       "lasers": {"laser1": {"x": 0.07, "y": -0.14}}}  # fmt: skip
    config = parse_robot_config(data, "test robot")
    assert config.nominal_wheels("carpet1")[0] == 0.0955
    middle = sum(config.odometry["right_radius"]) / 2
    assert config.nominal_wheels("carpet1")[1] == pytest.approx(middle)
    assert config.nominal_laser("laser1")[:2] == (0.07, -0.14)
    result, _ = _fit(drive, data)
    out = calibration_json(result)
    assert out["nominal"]["floors"]["carpet1"]["left_radius"] == 0.0955
    assert out["nominal"]["lasers"]["laser1"]["x"] == 0.07
    # The result beats its nominal parameters on the objective it optimised (the I(m) of
    # these nominal values, close to the truth, can be higher than a quick calibration's).
    assert out["objective_value"] > out["nominal"]["objective_value"]
    assert 0 < out["nominal"]["map_information"] < 2
    assert out["map"] == {"projection": "rays", "scan_step": 5, "beam_step": 1,
                          "scans": len(result.problem.scans), "resolution": 0.025}  # fmt: skip
    # Every stage counts: the swarm, the refinement and the jackknife's 14 half-sample
    # refinements (each CMA-ES stops at whole populations within its budget), then the
    # checks: the result and the nominal, two probes a parameter and a floor's scale, and
    # the result and the nominal by the other objective.
    swarm = QUICK["generations"] * QUICK["swarm_size"]
    space = result.problem.space
    checks = 2 + 2 * space.size + 2 * len(space.floors) + 2
    assert swarm + QUICK["refine_evaluations"] < out["evaluations"] <= swarm + QUICK[
        "refine_evaluations"] + 14 * QUICK["spread_evaluations"] + checks
    assert list(out["stage_seconds"]) == ["prepare", "swarm", "refine", "spread", "checks",
                                          "report"]  # fmt: skip
    assert all(v >= 0 for v in out["stage_seconds"].values())
    json.dumps(out, allow_nan=False)


@pytest.mark.parametrize(
    ("nominal", "fragment"),
    [
        ({"odometry": {"left_raduis": 0.09}}, "did you mean 'left_radius'"),
        ({"lasers": {"laser1": {"x": "near"}}}, "nominal.lasers.laser1.x must be a number"),
        ({"wheels": {}}, "unknown key 'nominal.wheels'"),
    ],
)
def test_bad_nominal_sections(nominal: dict, fragment: str) -> None:
    data = _robot_data()
    data["nominal"] = nominal
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        parse_robot_config(data, "test robot")


def test_short_logs_keep_enough_scans() -> None:
    class Rows:
        def __init__(self, n: int) -> None:
            self.inside = np.arange(n)

    rows = (Rows(756), Rows(900))
    assert scan_step_for(rows, 40, 0) == 40  # type: ignore[arg-type]
    assert scan_step_for(rows, 40, 80) == 9  # type: ignore[arg-type]
    assert scan_step_for(rows, 5, 700) == 1  # type: ignore[arg-type]
    assert scan_step_for(rows, 5, 100) == 5  # type: ignore[arg-type]
    # The finest step holds however short the log; it never makes a step coarser.
    assert scan_step_for(rows, 10, 350, finest=2) == 2  # type: ignore[arg-type]
    assert scan_step_for(rows, 10, 700, finest=2) == 2  # type: ignore[arg-type]
    assert scan_step_for(rows, 10, 300, finest=2) == 2  # type: ignore[arg-type]
    assert scan_step_for(rows, 1, 350, finest=2) == 1  # type: ignore[arg-type]
    # A long log: at most ``at_most`` of any laser.
    assert scan_step_for(rows, 5, 0, 100) == 9  # type: ignore[arg-type]


def test_a_floor_seen_in_few_stretches_of_the_drive_is_not_determined(drive: Session) -> None:
    """The 90 s drive crosses carpet1 briefly: the jackknife cannot measure how well its
    parameters are known, so they are reported as not determined, with the count."""
    result, said = _fit(drive)
    d = result.determination["carpet1.left_radius"]
    assert d.blocks < 3 and not d.determined
    assert {"carpet1.left_radius", "carpet1.right_radius", "carpet1.inv_separation"} <= set(
        result.undetermined
    )
    assert result.determination["blue_rubber.left_radius"].blocks >= 3
    assert result.determination["laser1.x"].blocks >= 3
    assert any(m.startswith("carpet1.left_radius is not determined")
               and f"seen in only {d.blocks} of the stretches" in m for m in said)  # fmt: skip


def test_pycma_is_imported_without_scipy_stats_and_pyplot() -> None:
    """The refinement's import of pycma leaves out the 0.5 s of modules it does not use, and
    leaves them importable for everyone else (a fresh interpreter: this one has them)."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from floorcal.calib.problem import ParameterSpace\n"
        "from floorcal.calib.refine import refine\n"
        "space = ParameterSpace(('floor',), ('laser',), np.zeros(6), np.ones(6))\n"
        "def bowl(xs):\n"
        "    return -((np.atleast_2d(xs) - 0.3) ** 2).sum(axis=1)\n"
        "assert 'cma' not in sys.modules\n"
        "assert 0 < refine(space, bowl, np.full(6, 0.5), 20, 1, 0.1).evaluations <= 20\n"
        "cma = sys.modules['cma']\n"
        "assert cma.CMAEvolutionStrategy\n"
        "assert 'scipy.stats' not in sys.modules and 'matplotlib.pyplot' not in sys.modules\n"
        "import scipy.stats, matplotlib.pyplot\n"
        "assert scipy.stats.kendalltau\n"
        "assert 0 < refine(space, bowl, np.full(6, 0.5), 20, 1, 0.1).evaluations <= 20\n"
        "assert sys.modules['cma'] is cma\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
