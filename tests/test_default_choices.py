"""What the default preset decides on its own: each laser's time offset (looked for before
the search), the objective (crispness or thinness, by the drive's evidence), the number
of restarts (by the log's size), and the warnings when a result is not to be believed."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.engine import (
    AUTO_RESTARTS,
    FLAT_DROP,
    Calibrator,
    Determination,
    _Candidate,
)
from floorcal.calib.jackknife import PEAK_SPREADS
from floorcal.calib.objectives import AUTO, AUTO_OBJECTIVES
from floorcal.calib.problem import CalibrationWarning, Problem
from floorcal.calib.stage import Run, StageResult
from floorcal.calib.time_offsets import FOUND_GAIN, FOUND_OFFSET, SEARCH_HALF_WIDTH, OffsetScan
from floorcal.log.session import Session
from floorcal.sim.simulate import DEFAULT_LASERS, SimConfig, simulate

LATENCY = 0.060  # s: laser1's scans stamped this long after they were measured
QUICK = {"generations": 4, "swarm_size": 10, "refine_evaluations": 60, "spread_evaluations": 30}


def drive(latency: float = 0.0, seed: int = 5) -> Session:
    config = SimConfig.default()
    config.duration = 90.0
    config.lasers = [replace(m, latency=latency) if m.name == "laser1" else m
                     for m in DEFAULT_LASERS]  # fmt: skip
    return simulate(config, seed=seed)


@pytest.fixture(scope="module")
def exact() -> Session:
    return drive()


@pytest.fixture(scope="module")
def late() -> Session:
    return drive(LATENCY)


def prepared(session: Session, preset: str = "default", **overrides: object) -> Problem:
    config = load_robot_config(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        return Calibrator(config, settings_for(preset, config, {**QUICK, **overrides})).prepare(
            session)  # fmt: skip


# ---------------------------------------------------------------- the time offset


def test_a_late_laser_is_found_and_calibrated_around_its_offset(late: Session) -> None:
    problem = prepared(late)
    scans = {s.laser: s for s in problem.time_offset_scans}
    assert set(scans) == {"laser1", "laser2"}
    found = scans["laser1"]
    assert found.found and abs(found.peak + LATENCY) <= 0.010, found
    assert found.gain > FOUND_GAIN
    assert not scans["laser2"].found  # its stamps are exact
    assert problem.space.timed == ("laser1",)
    k = problem.space.names.index("laser1.time_offset")
    assert problem.space.lower[k] == pytest.approx(found.peak - SEARCH_HALF_WIDTH)
    assert problem.space.upper[k] == pytest.approx(found.peak + SEARCH_HALF_WIDTH)
    assert problem.space.nominal_point[k] == 0.0  # the nominal: the stamps as they are
    assert "time offset found" in found.describe() and "calibrated within" in found.describe()


def test_exact_stamps_are_used_as_they_are(exact: Session) -> None:
    problem = prepared(exact)
    assert len(problem.time_offset_scans) == 2
    for scan in problem.time_offset_scans:
        assert not scan.found and scan.bounds is None
        assert abs(scan.peak) <= FOUND_OFFSET or scan.gain <= FOUND_GAIN
        assert "no time offset found" in scan.describe()
    assert problem.space.timed == ()


def test_a_config_offset_or_the_paper_preset_skips_the_look(late: Session) -> None:
    assert prepared(late, "paper").time_offset_scans == ()
    assert prepared(late, time_offset_scan=0.0).time_offset_scans == ()
    config = load_robot_config(None)
    config.lasers["laser1"]["time_offset"] = (0.0, 0.0)  # the user's: fixed at the stamps
    settings = settings_for("default", config, QUICK)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        problem = Calibrator(config, settings).prepare(late)
    assert [s.laser for s in problem.time_offset_scans] == ["laser2"]
    assert problem.space.timed == ()


def test_the_found_rule_needs_both_the_offset_and_the_gain() -> None:
    assert OffsetScan("a", -0.1, 0.05, 0.3).found
    assert not OffsetScan("a", -0.1, FOUND_GAIN / 2, 0.3).found  # a flat curve
    assert not OffsetScan("a", FOUND_OFFSET / 2, 0.05, 0.3).found  # at the stamps
    assert OffsetScan("a", 0.1, 0.05, 0.3).as_dict()["bounds"] == pytest.approx(
        (0.1 - SEARCH_HALF_WIDTH, 0.1 + SEARCH_HALF_WIDTH))  # fmt: skip


def test_the_default_calibrates_the_found_offset(late: Session) -> None:
    config = load_robot_config(None)
    settings = settings_for("default", config, {"refine_evaluations": 600, "objective":
                                                "crispness", "spread_evaluations": 0})  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        result = Calibrator(config, settings).fit(late)
    # On a 90 s drive and a small budget, within 10 ms (the benchmark's corridor: 3 ms).
    offset = result.calibration.lasers["laser1"].time_offset
    assert abs(offset + LATENCY) < 0.010, offset
    assert result.calibration.lasers["laser2"].time_offset == 0.0


# ---------------------------------------------------------------- the objective


def test_auto_runs_both_objectives_and_says_which_it_kept(exact: Session) -> None:
    config = load_robot_config(None)
    settings = settings_for("default", config, QUICK)
    assert settings.objective == AUTO
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        result = Calibrator(config, settings).fit(exact)
    choice = result.checks["objective_choice"]
    assert choice["by"] == "measurement" and "crispness" in choice["candidates"]
    assert result.settings.objective == choice["chosen"] in AUTO_OBJECTIVES
    assert choice["reason"].startswith(f"{choice['chosen']}: ")
    # Thinness runs only when crispness's result shows the contraction's mark.
    trigger = choice["trigger"]
    assert trigger["needed"] == ("thinness" in choice["candidates"])
    assert trigger["needed"] == (bool(trigger["at_bound"])
                                 or trigger["at_result"] < trigger["at_nominal"])  # fmt: skip
    if not trigger["needed"]:
        assert "thinness was not run" in choice["reason"]
    other = result.checks["other_objective"]
    assert other != result.settings.objective
    assert math.isfinite(result.checks["other_objective_value"])


def test_an_objective_the_settings_name_is_kept(exact: Session) -> None:
    config = load_robot_config(None)
    settings = settings_for("default", config, {**QUICK, "objective": "thinness"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        result = Calibrator(config, settings).fit(exact)
    assert result.settings.objective == "thinness"
    assert result.checks["objective_choice"]["by"] == "the settings"
    assert result.checks["other_objective"] == "crispness"


def _candidate(problem: Problem, name: str, x: np.ndarray, spread: np.ndarray) -> _Candidate:
    settings = replace(problem.settings, objective=name)
    c = _Candidate(settings, None, None)  # type: ignore[arg-type]
    c.x, c.spread = x, spread
    return c


def test_the_choice_prefers_no_bound_then_the_smaller_spread(exact: Session) -> None:
    problem = prepared(exact)
    space = problem.space
    middle = space.midpoint
    narrow, wide = 0.01 * space.width, 0.02 * space.width
    at_bound = middle.copy()
    at_bound[0] = space.lower[0]
    # The smaller spread wins when neither is at a bound...
    chosen, choice = Calibrator._choose(space, [_candidate(problem, "crispness", middle, wide),
                                                _candidate(problem, "thinness", middle, narrow)],
                                        {"needed": True})  # fmt: skip
    assert chosen.settings.objective == "thinness" and "agree more closely" in choice["reason"]
    # ...and no parameter at a bound wins over a smaller spread.
    chosen, choice = Calibrator._choose(space, [_candidate(problem, "crispness", middle, wide),
                                                _candidate(problem, "thinness", at_bound,
                                                           narrow)], {"needed": True})  # fmt: skip
    assert chosen.settings.objective == "crispness"
    assert space.names[0] in choice["reason"] and "at a bound" in choice["reason"]


def test_thinness_runs_when_crispness_shows_the_contractions_mark(exact: Session) -> None:
    """Thinness runs after crispness when crispness's result is at a bound, scores below
    the nominal by thinness, or thinness prefers a translation scale over 1 % longer."""
    problem = prepared(exact)
    space = problem.space
    settings = replace(problem.settings, objective="thinness")

    def thinness(at_result: float, at_nominal: float, shorter: float, longer: float):
        values = _FixedObjective([at_result, at_nominal, shorter, longer])
        return _Candidate(settings, None, values)  # type: ignore[arg-type]

    inside = _candidate(problem, "crispness", space.midpoint, 0.01 * space.width)
    calm = Calibrator._alternative_needed(space, inside, thinness(2.0, 1.0, 1.9, 1.9))
    assert not calm["needed"] and calm["preferred_scale"] == pytest.approx(1.0)
    at_bound = space.midpoint.copy()
    at_bound[3] = space.upper[3]
    edge = _candidate(problem, "crispness", at_bound, 0.01 * space.width)
    trigger = Calibrator._alternative_needed(space, edge, thinness(2.0, 1.0, 1.9, 1.9))
    assert trigger["needed"] and trigger["at_bound"] == [space.names[3]]
    below = Calibrator._alternative_needed(space, inside, thinness(1.0, 2.0, 0.9, 0.9))
    assert below["needed"] and below["at_result"] < below["at_nominal"]
    # A parabola through (0.99, 1.9), (1, 2), (1.01, 2.05) peaks 1.5 % longer...
    longer = Calibrator._alternative_needed(space, inside, thinness(2.0, 1.0, 1.9, 2.05))
    assert longer["needed"] and longer["preferred_scale"] == pytest.approx(1.015)
    # ...and one rising all the way counts as two probes (2 %) longer.
    rising = Calibrator._alternative_needed(space, inside, thinness(2.0, 1.0, 1.9, 2.1))
    assert rising["needed"] and rising["preferred_scale"] == pytest.approx(1.02)
    # The mark decides the choice over a smaller spread.
    chosen, choice = Calibrator._choose(space, [
        _candidate(problem, "crispness", space.midpoint, 0.01 * space.width),
        _candidate(problem, "thinness", space.midpoint, 0.02 * space.width)], rising)
    assert chosen.settings.objective == "thinness" and "longer" in choice["reason"]


class _FixedObjective:
    """The values an objective returns, one a row, whatever the rows."""

    def __init__(self, values: list[float]) -> None:
        self.values = values

    def __call__(self, xs: np.ndarray) -> np.ndarray:
        assert len(xs) == len(self.values)
        return np.array(self.values)


# ---------------------------------------------------------------- restarts and warnings


def test_restarts_follow_the_objective() -> None:
    config = load_robot_config(None)
    settings = settings_for("default", config, QUICK)
    assert settings.restarts == 0
    auto = Calibrator(config, settings)
    assert auto._restarts("thinness") == AUTO_RESTARTS["thinness"] == 3
    assert auto._restarts("crispness") == 1 and auto._restarts("map_information") == 1
    assert Calibrator(config, replace(settings, restarts=2))._restarts("thinness") == 2


def _runs(space_free, ends: np.ndarray, values: list[float]) -> list[Run]:
    us = space_free.to_unit(ends)
    return [Run(StageResult(u, v, 0, []), us) for u, v in zip(us, values, strict=True)]


def test_restarts_on_different_peaks_are_warned_with_their_numbers(exact: Session) -> None:
    problem = prepared(exact)
    space = problem.space
    jackknife = 0.001 * space.width
    ends = np.tile(space.midpoint, (3, 1))
    ends[2, 2] += 5 * PEAK_SPREADS * jackknife[2]  # one restart far along l
    c = _candidate(problem, "crispness", ends[0], jackknife)
    c.runs = _runs(space.free, ends, [3.0, 2.9, 2.95])
    c.spread_parts = {"jackknife": jackknife}
    before = len(problem.warnings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        Calibrator._warn_restarts(problem, space, c)
    said = problem.warnings[before:]
    assert len(said) == 1 and "more than one peak" in said[0] and space.names[2] in said[0]
    assert "3, 2.9, 2.95" in said[0]
    # Restarts within the jackknife's spread of each other: no warning.
    close = np.tile(space.midpoint, (3, 1))
    c.runs = _runs(space.free, close, [3.0, 2.9, 2.95])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        Calibrator._warn_restarts(problem, space, c)
    assert len(problem.warnings) == before + 1


def test_a_map_below_the_nominal_is_warned_by_each_figure(exact: Session) -> None:
    problem = prepared(exact)
    checks = {"other_objective": "thinness", "other_objective_value": -20.0,
              "nominal_other_objective_value": -18.0}  # fmt: skip
    report = {"map_information": 0.9795, "nominal_map_information": 0.9842}
    before = len(problem.warnings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        Calibrator._warn_below_nominal(problem, "crispness", 11.0, 10.0, checks, report)
    said = problem.warnings[before:]
    assert len(said) == 2  # I(m) and thinness, not crispness (it rose)
    assert "by I(m): 0.9795 against 0.9842" in said[0]
    assert "by thinness: -20 against -18" in said[1]


def test_a_flat_translation_scale_leaves_the_radii_undetermined() -> None:
    flat = Determination(0.01, 0.01, False, scale_drop=FLAT_DROP / 10, scale_step=0.01)
    assert not flat.determined
    assert any("translation scale" in r for r in flat.reasons())
    steep = Determination(0.01, 0.01, False, scale_drop=10 * FLAT_DROP, scale_step=0.01)
    assert steep.determined and steep.reasons() == []
    assert Determination(0.01, 0.01, False).determined  # not a radius: no scale probe


def test_a_real_fit_probes_each_floors_scale(exact: Session) -> None:
    config = load_robot_config(None)
    settings = settings_for("default", config, {**QUICK, "objective": "crispness"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        result = Calibrator(config, settings).fit(exact)
    for floor in result.problem.space.floors:
        for key in ("left_radius", "right_radius"):
            d = result.determination[f"{floor}.{key}"]
            assert math.isfinite(d.scale_drop) and 0 < d.scale_step < 0.1
        assert math.isnan(result.determination[f"{floor}.inv_separation"].scale_drop)
