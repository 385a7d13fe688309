"""The calibration: configure a :class:`Calibrator`, then ``fit(session)``.

The problem is built once from the session (:meth:`Calibrator.prepare`); every stage
takes its scans from it (:meth:`Problem.subset`). Per restart,
:func:`~floorcal.calib.search.swarm_search` maximises the objective over the
parameter box with SPSO-2011 in the unit cube, then
:func:`~floorcal.calib.refine.refine` runs CMA-ES from the swarm's best over more
scans until it stalls. :func:`~floorcal.calib.jackknife.parameter_spread` gives the
spread of every parameter: the balanced half-sample jackknife over stretches of the
drive (the refinement repeated on half-samples of them) with the restarts' variance
added; without it (no refinement or no budget for it) the restarts' standard
deviation, or that of the swarm's personal bests. Then the checks of what the log
determines (:class:`Determination`) and the reported map (:func:`report_problem`)
give the :class:`CalibrationResult`. Every stage's wall time is in the result's
``seconds``.

A parameter the config fixes (bounds min = max) is no dimension of any stage's search
(:class:`~floorcal.calib.problem.FreeSpace`), is not probed by the checks and is listed
as ``fixed``. Ctrl-C during the stages raises :class:`CalibrationInterrupted` with the
result of the best parameters evaluated so far (no spread, no checks), which
``floorcal calibrate`` writes.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from floorcal.calib.config import CalibrationSettings, ConfigError, RobotConfig, all_fixed_message
from floorcal.calib.jackknife import PEAK_SPREADS, parameter_spread
from floorcal.calib.objective import MapObjective
from floorcal.calib.objectives import AUTO, AUTO_OBJECTIVES, Objective, objective_for, other_name
from floorcal.calib.observability import summarise_motion
from floorcal.calib.problem import (
    AT_BOUND_FRACTION,
    CalibrationWarning,
    FreeSpace,
    ParameterSpace,
    Problem,
    build_problem,
    scan_step_for,
)
from floorcal.calib.refine import refine
from floorcal.calib.search import swarm_search
from floorcal.calib.stage import Progress, Run, Tally, TracePoint
from floorcal.calib.time_offsets import OffsetScan, scan_offsets
from floorcal.log.session import Session
from floorcal.robot.calibration import LASER_KEYS, TIME_OFFSET, WHEEL_KEYS, Calibration, ParamsError
from floorcal.robot.integrator import integrate


@dataclass
class CalibrationResult:
    problem: Problem
    x: np.ndarray  # best parameter vector
    map_information: float
    evaluations: int
    elapsed_s: float
    history: list[dict[str, Any]]  # best restart's generations, the spread's: generation, best...
    spread: np.ndarray  # per parameter, same units
    restarts_x: np.ndarray  # (R, D) best of every restart
    restarts_f: np.ndarray  # (R,)
    grid_counts: np.ndarray  # packed counts of the map built with x (floorcal.calib.grid.unpack)
    trajectory: np.ndarray  # (N + 1, 3) robot pose at every wheel sample with x
    scan_poses: np.ndarray  # (S, 3) robot pose at every selected scan with x
    settings: CalibrationSettings = field(default_factory=CalibrationSettings)
    warnings: list[str] = field(default_factory=list)
    at_bound: list[str] = field(default_factory=list)  # FLOOR.KEY / LASER.KEY names
    objective_value: float = math.nan  # the optimised objective at x, on its last stage's scans
    nominal_objective_value: float = math.nan  # ... at the nominal parameters
    nominal_map_information: float = math.nan  # I(m) of the reported map, nominal parameters
    determination: dict[str, Determination] = field(default_factory=dict)  # by FLOOR.KEY name
    seconds: dict[str, float] = field(default_factory=dict)  # wall time of every stage
    # The objective's choice and the checks of the result against the nominal parameters
    # by the other objective (calibration.json's ``checks``); empty for an interrupted run.
    checks: dict[str, Any] = field(default_factory=dict)
    # The stage a Ctrl-C stopped ("swarm", "refine", "spread", "checks"); "" for a whole run.
    # An interrupted result is the best point evaluated so far: no spread (NaN), no checks.
    interrupted_stage: str = ""

    @property
    def interrupted(self) -> bool:
        return bool(self.interrupted_stage)

    @property
    def time_offset_scans(self) -> tuple[OffsetScan, ...]:
        """What the look for each laser's time offset before the search found (empty when
        it did not run: the config gave every laser's, or the preset does not look)."""
        return self.problem.time_offset_scans

    @property
    def fixed(self) -> list[str]:
        """Names of the parameters the config fixes (bounds min = max): not searched."""
        return self.problem.space.fixed_names

    @property
    def undetermined(self) -> list[str]:
        """Names of the parameters the log does not determine (a fixed one is neither
        determined nor undetermined)."""
        return [name for name, d in self.determination.items()
                if not d.fixed and not d.determined]  # fmt: skip

    @property
    def nominal(self) -> Calibration:
        space = self.problem.space
        where = f"nominal parameters of {self.problem.source}"
        return space.calibration(space.nominal_point, where)

    @property
    def calibration(self) -> Calibration:
        return self.problem.space.calibration(self.x, f"calibration of {self.problem.source}")

    @property
    def params(self) -> dict[str, dict[str, dict[str, float]]]:
        """calibration.json's ``floors`` and ``lasers``."""
        return self.calibration.to_dict()

    def spread_dict(self) -> dict[str, dict[str, dict[str, float]]]:
        """The spread in calibration.json's shape."""
        space = self.problem.space
        wheels = self.calibration.floors
        floors = {}
        for f, row in zip(space.floors, space.wheel_params(self.spread), strict=True):
            entry = dict(zip(WHEEL_KEYS, map(float, row), strict=True))
            # The spread of separation follows from that of l: |dB| = B^2 |dl|.
            b = wheels[f].separation
            entry["separation"] = b * b * entry["inv_separation"]
            floors[f] = entry
        lasers = {}
        for j, row in zip(space.lasers, space.laser_rows(self.spread), strict=True):
            lasers[j] = dict(zip(LASER_KEYS, map(float, row[:3]), strict=True))
            if j in space.timed:  # a spread only for a calibrated time offset
                lasers[j][TIME_OFFSET] = float(row[3])
        return {"floors": floors, "lasers": lasers}


# The reported map: every 5th scan, less often past 700 scans of a laser (a 350 s drive
# at 10 Hz), so that a long drive's map costs no more than that (1,400 s: 3.4 s before).
REPORT_SCAN_STEP = 5
REPORT_MAX_SCANS = 700
"""The map every reported I(m) is of, whatever the preset: every 5th scan of each laser,
every beam, each traced from its own laser (``rays``), on the settings' grid."""

UNDETERMINED_FRACTION = 0.1
"""A parameter whose spread exceeds this fraction of its search range is not determined."""

MIN_BLOCKS = 3
"""A floor seen in fewer of the jackknife's stretches than this is not determined: the
half-samples without those stretches have no scans on it to re-estimate its parameters
from, so the jackknife's spread says nothing about how well the drive determines them."""

AUTO_RESTARTS = {"thinness": 3}
"""With ``restarts: 0``, the restarts of each objective (1 for one not named): thinness,
whose 20 cm line cells give it more than one peak on the long drives it is chosen for
(both rover drives, every seed: docs/calibration.md), gets three, the best kept and their
span in the spread; crispness's single run was honest on every simulated session."""

FLAT_STEP = 0.1  # fraction of a parameter's search range probed either side of the result
FLAT_DROP = 1e-3  # relative fall of the objective over FLAT_STEP below which it is flat
HISTORY_MAPS = 8  # history entries (evenly spaced, and the last) whose I(m) is computed


SCALE_PROBE = 0.01  # relative: the translation scale probed either side of a result
TRIGGER_EVALUATIONS = 4  # of the look for the contraction's mark (Calibrator._alternative_needed)
SCALE_SHORTFALL = 0.01
"""Thinness preferring a translation scale this much longer than crispness's result is the
contraction's mark (on the rover's drives crispness peaks 2 % short of thinness along the
nominal's scale; in the closed rooms thinness's own scale error is at most 0.4 %)."""


def scaled(space: ParameterSpace, x: np.ndarray, k: float, floor: int | None = None) -> np.ndarray:
    """``x`` with the translation scale of ``floor`` (every floor when None) times ``k``:
    both radii times k and l = 1/B divided by it (the same turns, k times the travel)."""
    out = np.array(x, dtype=np.float64)
    floors = range(len(space.floors)) if floor is None else (floor,)
    for f in floors:
        at = f * len(WHEEL_KEYS)
        for key in ("left_radius", "right_radius"):
            out[at + WHEEL_KEYS.index(key)] *= k
        out[at + WHEEL_KEYS.index("inv_separation")] /= k
    return out


def report_problem(problem: Problem) -> Problem:
    """The problem of the map every reported I(m) and picture is of (:data:`REPORT_SCAN_STEP`,
    :data:`REPORT_MAX_SCANS`)."""
    step = scan_step_for(problem.laser_rows, REPORT_SCAN_STEP, 0, REPORT_MAX_SCANS)
    return problem.subset(scan_step=step, scan_offset=0, beam_step=1, projection="rays")


@dataclass(frozen=True)
class Determination:
    """How well the log determines one parameter (calibration.json ``determination``)."""

    spread_fraction: float  # spread / search range
    objective_drop: float  # relative fall of the objective FLAT_STEP of the range either side
    at_bound: bool
    blocks: int = MIN_BLOCKS  # jackknife stretches that hold its floor (all, for a laser)
    fixed: bool = False  # by the config (min = max): not searched, nothing to determine
    # A wheel radius: the relative fall of the objective when its floor's translation
    # scale (both radii and the separation) moves by scale_step either way; NaN otherwise.
    scale_drop: float = math.nan
    scale_step: float = math.nan  # relative

    @property
    def determined(self) -> bool:
        return (not self.fixed and self.spread_fraction <= UNDETERMINED_FRACTION
                and self.blocks >= MIN_BLOCKS and self.objective_drop >= FLAT_DROP
                and not self.scale_drop < FLAT_DROP and not self.at_bound)  # fmt: skip

    def reasons(self) -> list[str]:
        """Why it is not determined, apart from the bound (warned about on its own); none
        for a fixed parameter."""
        if self.fixed:
            return []
        out = []
        if not self.spread_fraction <= UNDETERMINED_FRACTION:
            out.append(f"its spread is {100 * self.spread_fraction:.0f} % of its search range "
                       f"(more than {100 * UNDETERMINED_FRACTION:g} %)")  # fmt: skip
        if self.blocks < MIN_BLOCKS:
            out.append(f"its floor is seen in only {self.blocks} of the stretches of the drive "
                       f"its spread is measured over (fewer than {MIN_BLOCKS})")  # fmt: skip
        if self.scale_drop < FLAT_DROP:
            out.append(f"the drive barely constrains its floor's translation scale: moving "
                       f"both radii and the separation by {100 * self.scale_step:.2g} % "
                       f"changes the objective by only {100 * self.scale_drop:.2g} % (less "
                       f"than {100 * FLAT_DROP:g} %)")  # fmt: skip
        if not self.objective_drop >= FLAT_DROP:
            out.append(f"the objective falls by only {100 * self.objective_drop:.2g} % "
                       f"{100 * FLAT_STEP:g} % of its range either side (less than "
                       f"{100 * FLAT_DROP:g} %)")  # fmt: skip
        return out


def trajectory(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Robot pose at every wheel sample for the parameter vector ``x``, (N + 1, 3)."""
    return integrate(problem.dphi, problem.floor_of_interval, problem.space.wheel_params(x))


class CalibrationInterrupted(KeyboardInterrupt):
    """Ctrl-C during a calibration's stages, with the result of the best parameters
    evaluated so far as its ``result`` (``interrupted_stage`` set, no spread, no checks).
    It is a KeyboardInterrupt: uncaught, it stops a program as Ctrl-C does."""

    def __init__(self, result: CalibrationResult) -> None:
        super().__init__(f"interrupted during the {result.interrupted_stage} stage")
        self.result = result


class _Tracked:
    """An objective that keeps the best value it has returned and its parameter vector,
    which an interrupted calibration reports; its values are the objective's own."""

    def __init__(self, objective: Objective) -> None:
        self.objective = objective
        self.problem = objective.problem
        self.best = -math.inf
        self.best_x: np.ndarray | None = None
        self.calls = 0  # evaluations made through it

    @property
    def evaluations(self) -> int:
        return self.objective.evaluations

    def __call__(self, xs: np.ndarray) -> np.ndarray:
        values = self.objective(xs)
        flat = np.asarray(values, dtype=np.float64).reshape(-1)
        self.calls += flat.size
        if flat.size:
            finite = np.where(np.isnan(flat), -np.inf, flat)
            k = int(np.argmax(finite))
            if finite[k] > self.best:
                self.best = float(finite[k])
                self.best_x = np.asarray(xs, dtype=np.float64).reshape(flat.size, -1)[k].copy()
        return values


@dataclass(eq=False)
class _Candidate:
    """The stages run with one objective: its settings, its objectives (tracked), restarts,
    best point and spread."""

    settings: CalibrationSettings
    searched: _Tracked
    refined: _Tracked | None
    runs: list[Run] = field(default_factory=list)
    x: np.ndarray | None = None
    spread: np.ndarray | None = None  # set once its spread stage has ended
    spread_traces: list[list[TracePoint]] = field(default_factory=list)
    spread_parts: dict[str, np.ndarray] = field(default_factory=dict)  # jackknife, restarts


class Calibrator:
    """Estimator-like: settings in the constructor, work in :meth:`fit`."""

    def __init__(
        self,
        config: RobotConfig,
        settings: CalibrationSettings,
        progress: Callable[[Progress], None] | None = None,
    ) -> None:
        self.config = config
        self.settings = settings
        self.progress = progress

    def prepare(self, session: Session) -> Problem:
        """The search stage's problem, with a warning per floor whose motion leaves
        parameters unobservable."""
        config, offsets = self._time_offsets(session)
        problem = replace(build_problem(session, config, self.settings),
                          time_offset_scans=tuple(offsets))
        space = problem.space
        motion = summarise_motion(problem.wheel_stamps, problem.dphi, problem.floor_of_interval,
                                  space.floors, space.wheel_params(space.midpoint))  # fmt: skip
        for m in motion:
            missing = m.missing()
            if missing:
                problem.warn(
                    f"floor {m.floor}: the drive has no {' and no '.join(missing)} "
                    f"(straight {m.straight_s:.0f} s, spin {m.spin_s:.0f} s, arc {m.arc_s:.0f} s): "
                    "its odometry parameters are not all observable",
                )
        return problem

    def _time_offsets(self, session: Session) -> tuple[RobotConfig, list[OffsetScan]]:
        """The config the calibration runs with, and the look for the time offset of every
        laser whose config gives none (``time_offset_scan`` > 0): a found offset's bounds
        are added (:mod:`floorcal.calib.time_offsets`)."""
        s, config = self.settings, self.config
        lasers = [j for j in config.lasers if not config.time_offset_given(j)]
        if s.time_offset_scan <= 0 or not lasers:
            return config, []
        width = s.time_offset_scan
        with warnings.catch_warnings():  # the calibration's own problem warns once, below
            warnings.simplefilter("ignore", CalibrationWarning)
            probe = build_problem(session, config.with_time_offsets(
                {j: (-width, width) for j in lasers}), s)  # fmt: skip
        first = AUTO_OBJECTIVES[0] if s.objective == AUTO else s.objective
        space = probe.space
        if space.fixed[:space.time_slice.start].all():  # all else fixed: nothing to calibrate
            return config, []
        objective = objective_for(probe, replace(s, objective=first))
        offsets = scan_offsets(objective, space.nominal_point, space.names, lasers, width)
        found = {o.laser: o.bounds for o in offsets if o.bounds is not None}
        return (config.with_time_offsets(found) if found else config), offsets

    @staticmethod
    def _planned_evaluations(s: CalibrationSettings, size: int, floors: int) -> int:
        """Evaluations planned over all stages for ``size`` searched parameters on
        ``floors`` floors (a stage may stop early)."""
        swarm = s.restarts * s.generations * s.swarm_size
        refinement = s.restarts * s.refine_evaluations
        spread = 2 * (s.spread_blocks - 1) * s.spread_evaluations if s.jackknife else 0
        # The result and the nominal point, two probes each parameter and each floor's
        # scale, then the result and the nominal point by the other objective.
        checks = 2 + 2 * size + 2 * floors + 2
        return swarm + refinement + spread + checks

    def fit(self, session: Session) -> CalibrationResult:
        """Calibrate ``session``; its errors and warnings name ``session.source``.

        A parameter the config fixes (bounds min = max) is not searched: the stages search
        the unit cube of the others (:class:`~floorcal.calib.problem.FreeSpace`), and every
        vector the objective gets carries it at its value. With every parameter fixed
        there is nothing to calibrate: :class:`ConfigError`.

        ``objective: auto`` runs the stages with each objective of :data:`AUTO_OBJECTIVES`
        and keeps the result :meth:`_choose` prefers; ``restarts: 0`` runs as many as
        :meth:`_restarts` gives for each objective.

        Ctrl-C (KeyboardInterrupt) during the swarm, the refinement, the spread or the
        checks raises :class:`CalibrationInterrupted` with the result of the best
        parameters evaluated so far (:meth:`_interrupted`); before anything was evaluated
        it is the KeyboardInterrupt as it came.
        """
        start = time.perf_counter()
        problem = self.prepare(session)
        space = problem.space
        if space.fixed.all():
            raise ConfigError(all_fixed_message(self.config.source, problem.source))
        free = space.free
        refine_problem = problem.refinement()
        s = self.settings.for_parameters(free.size)
        names = AUTO_OBJECTIVES if s.objective == AUTO else (s.objective,)
        candidates = []
        for name in names:
            cs = replace(s, objective=name, restarts=self._restarts(name))
            refined = _Tracked(objective_for(refine_problem, cs)) if s.refine_evaluations else None
            candidates.append(_Candidate(cs, _Tracked(objective_for(problem, cs)), refined))
        planned = [self._planned_evaluations(c.settings, free.size, len(space.floors))
                   for c in candidates]  # fmt: skip
        probes = TRIGGER_EVALUATIONS if len(candidates) > 1 else 0
        tally = Tally(self.progress, candidates[0].settings, sum(planned) + probes, start)
        tally.lap("prepare")
        current = candidates[0]
        chosen: _Candidate | None = None
        try:
            trigger: dict[str, Any] = {}
            for k, current in enumerate(candidates):
                if k == 1:
                    trigger = self._alternative_needed(space, candidates[0], candidates[1])
                    tally.done += TRIGGER_EVALUATIONS
                    if not trigger["needed"]:
                        tally.total -= sum(planned[1:])  # not run
                        break
                self._run_candidate(current, refine_problem, tally)
            ran = [c for c in candidates if c.spread is not None]
            chosen, choice = self._choose(space, ran, trigger)
            s, x, spread = chosen.settings, chosen.x, chosen.spread
            tally.settings = s
            tally.stage = "checks"
            at_bound = space.at_bound(x)
            final = chosen.refined if chosen.refined is not None else chosen.searched
            nominal = space.nominal_point
            values = final(np.stack([x, nominal]))
            tally.done += 2
            determination = self._determination(space, final, x, float(values[0]), spread,
                                                {name for name, *_ in at_bound}, tally,
                                                self._floor_blocks(refine_problem))  # fmt: skip
            if trigger and chosen is candidates[0]:  # the look for the mark evaluated them
                other_values = [trigger["at_result"], trigger["at_nominal"]]
            else:
                other = self._other_objective(refine_problem, s, candidates, chosen)
                other_values = other(np.stack([x, nominal]))
                tally.done += 2
        except KeyboardInterrupt:
            done = chosen or next((c for c in candidates if c.spread is not None), current)
            result = self._interrupted(problem, done.searched, done.refined, done.runs,
                                       done.x if done.spread is not None else None, tally,
                                       start)  # fmt: skip
            if result is None:  # nothing evaluated yet: nothing to keep
                raise
            raise CalibrationInterrupted(result) from None
        self._warn_at_bound(problem, at_bound)
        self._warn_restarts(problem, space, chosen)
        # The last progress report counts the nominal point and the checks too.
        tally.report("checks", 0, 1, 1, float(values[0]), float(values[0]), tally.done)
        for name, d in determination.items():
            if d.reasons():
                problem.warn(f"{name} is not determined by the log: {' and '.join(d.reasons())}")
        tally.lap("checks")

        best = int(np.argmax([run.result.value for run in chosen.runs]))
        report = self._report(problem, x, nominal, chosen.runs[best].trace, chosen.spread_traces)
        tally.lap("report")
        checks = {
            "objective_choice": choice,
            "other_objective": other_name(s.objective),
            "other_objective_value": float(other_values[0]),
            "nominal_other_objective_value": float(other_values[1]),
        }
        self._warn_below_nominal(problem, s.objective, float(values[0]), float(values[1]),
                                 checks, report)  # fmt: skip
        return CalibrationResult(
            x=x,
            evaluations=tally.done,
            elapsed_s=time.perf_counter() - start,
            spread=spread,
            restarts_x=np.array([free.from_unit(run.result.u) for run in chosen.runs]),
            restarts_f=np.array([run.result.value for run in chosen.runs]),
            settings=s,
            warnings=list(problem.warnings),
            at_bound=[name for name, *_ in at_bound],
            objective_value=float(values[0]),
            nominal_objective_value=float(values[1]),
            determination=determination,
            seconds=dict(tally.seconds),
            checks=checks,
            **report,
        )

    def _run_candidate(self, c: _Candidate, refine_problem: Problem, tally: Tally) -> None:
        """The restarts of ``c``'s objective (swarm, then refinement), its best point, then
        the spread of the refinement's problem ``refine_problem``, into ``c``."""
        space = refine_problem.space
        free = space.free
        tally.settings = c.settings
        for r in range(c.settings.restarts):
            self._run(free, c.searched, c.refined, r, tally, c.runs, c.settings)
        best = int(np.argmax([run.result.value for run in c.runs]))
        c.x = free.from_unit(c.runs[best].result.u)
        tally.stage = "spread"
        spread = parameter_spread(refine_problem, c.runs, c.x, c.settings, tally,
                                  traces=c.spread_traces, parts=c.spread_parts)  # fmt: skip
        c.spread = np.where(space.fixed, 0.0, spread)  # a fixed parameter's is 0 exactly
        tally.lap("spread")

    def _restarts(self, objective: str) -> int:
        """The settings' restarts, or with ``restarts: 0`` those of :data:`AUTO_RESTARTS`
        for ``objective`` (1 for one it does not name)."""
        if self.settings.restarts > 0:
            return self.settings.restarts
        return AUTO_RESTARTS.get(objective, 1)

    @staticmethod
    def _alternative_needed(
        space: ParameterSpace, first: _Candidate, second: _Candidate
    ) -> dict[str, Any]:  # fmt: skip
        """Whether ``objective: auto`` runs its second objective (thinness) after the first
        (crispness): when the first's result shows the mark of the contraction crispness
        has on long drives: a parameter at a bound of its search range, a map the second
        objective rates below the nominal parameters', or a translation scale the second
        prefers more than :data:`SCALE_SHORTFALL` longer (a parabola through it at the
        result's scale and :data:`SCALE_PROBE` either side, every floor's radii and
        separation together). Four evaluations on the refinement's scans. On the
        simulated closed-room and corridor sessions crispness shows none of these, and
        where thinness ran too its spread was the larger (docs/calibration.md, "What the
        default does on its own")."""
        assert first.x is not None
        objective = second.refined if second.refined is not None else second.searched
        rows = [first.x, space.nominal_point,
                *(scaled(space, first.x, k) for k in (1 - SCALE_PROBE, 1 + SCALE_PROBE))]
        at_result, at_nominal, shorter, longer = map(float, objective(np.array(rows)))
        # The parabola's peak, within 2 probes either side; no peak between the probes:
        # 2 probes towards the higher side.
        curvature = 2 * at_result - shorter - longer
        side = 1.0 if longer > shorter else -1.0
        step = (longer - shorter) / (2 * curvature) if curvature > 0 else 2 * side
        prefers = 1 + SCALE_PROBE * float(np.clip(step, -2.0, 2.0))
        at_bound = [name for name, *_ in space.at_bound(first.x)]
        needed = bool(at_bound) or at_result < at_nominal or prefers - 1 > SCALE_SHORTFALL
        return {"needed": needed, "at_bound": at_bound, "objective": second.settings.objective,
                "at_result": at_result, "at_nominal": at_nominal,
                "preferred_scale": prefers}  # fmt: skip

    @staticmethod
    def _choose(
        space: ParameterSpace, candidates: list[_Candidate], trigger: dict[str, Any]
    ) -> tuple[_Candidate, dict[str, Any]]:
        """The candidate to report, and why (calibration.json's ``objective_choice``).

        One candidate: the objective the settings name, or with ``objective: auto`` the
        first when ``trigger`` (:meth:`_alternative_needed`) found no reason to run the
        second. Of several: the one with fewer marks of the contraction of long drives
        (docs/calibration.md): parameters at a bound of their search range (an optimum
        the bounds cut off is one the objective is biased towards), and for the first
        a translation scale the second prefers more than :data:`SCALE_SHORTFALL` longer;
        then the one whose estimates
        agree best over the half-samples of the drive: the smaller geometric mean, over
        the searched parameters, of the spread as a fraction of the search range."""
        free = ~space.fixed
        figures = {}
        for k, c in enumerate(candidates):
            assert c.x is not None and c.spread is not None
            relative = c.spread[free] / space.width[free]
            at_bound = [name for name, *_ in space.at_bound(c.x)]
            marks = [f"{name} at a bound of its search range" for name in at_bound]
            if k == 0 and trigger.get("preferred_scale", 1.0) - 1 > SCALE_SHORTFALL:
                marks.append(f"{trigger['objective']} prefers a translation scale "
                             f"{100 * (trigger['preferred_scale'] - 1):+.1f} % longer")
            figures[c.settings.objective] = {
                "at_bound": at_bound,
                "marks": marks,
                "spread_fraction": float(np.exp(np.mean(np.log(np.maximum(relative, 1e-12))))),
            }
        if len(candidates) == 1 and trigger:
            name, other = candidates[0].settings.objective, trigger["objective"]
            why = (f"no parameter at a bound, {other} rates its map above the nominal "
                   f"parameters' too ({trigger['at_result']:.6g} against "
                   f"{trigger['at_nominal']:.6g}) and prefers a translation scale "
                   f"{100 * (trigger['preferred_scale'] - 1):+.2f} % from it: no sign of the "
                   f"contraction of long drives, so {other} was not run")  # fmt: skip
            return candidates[0], {"chosen": name, "by": "measurement", "candidates": figures,
                                   "trigger": trigger, "reason": f"{name}: {why}"}
        if len(candidates) == 1:
            name = candidates[0].settings.objective
            return candidates[0], {"chosen": name, "by": "the settings", "candidates": figures,
                                   "reason": f"{name}: the objective the settings name"}
        ranked = sorted(candidates, key=lambda c: (len(figures[c.settings.objective]["marks"]),
                                                   figures[c.settings.objective]["spread_fraction"]))
        chosen, runner = ranked[0], ranked[1]
        a, b = (figures[c.settings.objective] for c in (chosen, runner))
        name, other = chosen.settings.objective, runner.settings.objective
        if len(a["marks"]) < len(b["marks"]):
            why = (f"{other}'s result shows the contraction's mark ({'; '.join(b['marks'])}), "
                   f"{name}'s " + ("; ".join(a["marks"]) or "none"))
        else:
            why = (f"its estimates agree more closely over half-samples of the drive: spread "
                   f"{100 * a['spread_fraction']:.3g} % of the search ranges (geometric mean) "
                   f"against {100 * b['spread_fraction']:.3g} % with {other}")
        return chosen, {"chosen": name, "by": "measurement", "candidates": figures,
                        "trigger": trigger, "reason": f"{name}: {why}"}

    @staticmethod
    def _other_objective(
        problem: Problem, s: CalibrationSettings, candidates: list[_Candidate],
        chosen: _Candidate,
    ) -> Objective:  # fmt: skip
        """The objective the result is checked with too (:func:`other_name`), on the
        refinement's scans: a candidate's when it ran, else made."""
        name = other_name(s.objective)
        for c in candidates:
            if c is not chosen and c.settings.objective == name:
                return c.refined if c.refined is not None else c.searched
        return objective_for(problem, replace(s, objective=name))

    @staticmethod
    def _warn_restarts(problem: Problem, space: ParameterSpace, chosen: _Candidate) -> None:
        """Warn when the restarts ended on different peaks: two of them further apart in a
        parameter than :data:`PEAK_SPREADS` times the spread the drive's stretches give
        (the reported spread holds their span then, :func:`parameter_spread`)."""
        if len(chosen.runs) < 2 or chosen.spread is None:
            return
        free = space.free
        ends = np.array([free.from_unit(run.result.u) for run in chosen.runs])
        apart = np.ptp(ends, axis=0)
        drive = chosen.spread_parts.get("jackknife")
        if drive is None:  # no jackknife: the restarts are the spread
            return
        ratio = np.where(space.fixed, 0.0, apart / np.maximum(drive, 1e-300))
        k = int(np.argmax(ratio))
        if ratio[k] <= PEAK_SPREADS:
            return
        values = [run.result.value for run in chosen.runs]
        problem.warn(
            f"the {chosen.settings.objective} of this log has more than one peak: its "
            f"{len(ends)} restarts ended up to {apart[k]:.3g} apart in {space.names[k]} "
            f"({ratio[k]:.1f} times the {drive[k]:.2g} the drive's stretches give), with "
            f"objective values {', '.join(f'{v:.6g}' for v in values)}; the best is kept and "
            "the restarts' span is part of the reported spread"
        )

    @staticmethod
    def _warn_below_nominal(
        problem: Problem, objective: str, value: float, nominal_value: float,
        checks: dict[str, Any], report: dict[str, Any],
    ) -> None:  # fmt: skip
        """Warn when the result's map scores below the nominal parameters' by the optimised
        objective, by I(m) of the reported map, or by the other objective."""
        scores = [(objective, value, nominal_value),
                  ("I(m)", report["map_information"], report["nominal_map_information"]),
                  (checks["other_objective"], checks["other_objective_value"],
                   checks["nominal_other_objective_value"])]  # fmt: skip
        for name, at_result, at_nominal in scores:
            if at_result < at_nominal:
                problem.warn(
                    f"the calibrated map scores below the nominal parameters' by {name}: "
                    f"{at_result:.6g} against {at_nominal:.6g}; the result may be on a wrong "
                    "peak or biased: look at map.png and compare with the nominal's "
                    "(floorcal evaluate)"
                )

    @staticmethod
    def _warn_at_bound(problem: Problem, at_bound: list[tuple[str, float, str, float]]) -> None:
        for name, value, side, bound in at_bound:
            problem.warn(
                f"{name} = {value:.6g} ended within {100 * AT_BOUND_FRACTION:g} % of its search "
                f"range of its {side} bound {bound:g}: the optimum may lie outside the bounds "
                "(widen them and calibrate again) or the log may not determine it"
            )

    def _report(
        self, problem: Problem, x: np.ndarray, nominal: np.ndarray, trace: list[TracePoint],
        spread: Sequence[list[TracePoint]] = (),
    ) -> dict[str, Any]:  # fmt: skip
        """The result's reported map of ``x`` (:func:`report_problem`): its problem, counts,
        I(m) (and the nominal parameters'), poses and the history of ``trace`` and of the
        spread's half-samples (``spread``)."""
        report = report_problem(problem)
        information = MapObjective(report, threads=self.settings.threads)
        grid_counts = information.map(x)
        history = self._history(trace, information, spread)
        map_information = information.information(x)
        nominal_map_information = information.information(nominal)
        scan_poses = information.scan_poses(x)
        return {
            "problem": report,
            "grid_counts": grid_counts,
            "history": history,
            "map_information": map_information,
            "nominal_map_information": nominal_map_information,
            "scan_poses": scan_poses,
            "trajectory": trajectory(report, x),
        }

    def _interrupted(
        self, problem: Problem, searched: _Tracked, refined: _Tracked | None, runs: list[Run],
        x: np.ndarray | None, tally: Tally, start: float,
    ) -> CalibrationResult | None:  # fmt: skip
        """The result of a calibration Ctrl-C stopped in ``tally.stage``: ``x`` once every
        run has ended (the spread, the checks), else the best point the refinement's
        objective has evaluated (the swarm's best too, evaluated on it), else the swarm's
        best; with that objective's value, no spread (NaN: unknown) and no checks. None
        if nothing was evaluated."""
        s = tally.settings  # the objective running: its restarts
        space = problem.space
        stage = tally.stage or "swarm"
        tally.lap(stage)
        def tracked() -> int:
            return searched.calls + (refined.calls if refined is not None else 0)

        before = tracked()
        counted = max(tally.done, tally.reported, before)  # an unfinished stage's too
        if x is not None:
            final = refined if refined is not None else searched
        elif refined is not None and refined.best_x is not None:
            if searched.best_x is not None:  # the swarm's best may beat it there
                refined(searched.best_x[None])
            final, x = refined, refined.best_x
        elif searched.best_x is not None:
            final, x = searched, searched.best_x
        else:
            return None
        nominal = space.nominal_point
        values = final(np.stack([x, nominal]))
        evaluations = counted + tracked() - before
        at_bound = space.at_bound(x)
        self._warn_at_bound(problem, at_bound)
        which = "refinement" if final is refined else "search"
        restart = f" (restart {tally.restart + 1} of {s.restarts})" if s.restarts > 1 else ""
        problem.warn(
            f"the calibration was interrupted during its {stage} stage{restart} after "
            f"{evaluations} evaluations: the result is the best parameter set evaluated so far "
            f"(on the {which}'s scans), with no spread and no checks of what the log determines"
        )
        done = [run for run in runs if refined is None or run.refinement is not None]
        restarts_x = [space.free.from_unit(run.result.u) for run in done]
        restarts_f = [run.result.value for run in done]
        if not any(np.array_equal(x, r) for r in restarts_x):
            restarts_x.append(x)
            restarts_f.append(float(values[0]))
        report = self._report(problem, x, nominal, runs[-1].trace if runs else [])
        tally.lap("report")
        return CalibrationResult(
            x=x,
            evaluations=evaluations,
            elapsed_s=time.perf_counter() - start,
            spread=np.where(space.fixed, 0.0, np.nan),  # unknown, not zero
            restarts_x=np.array(restarts_x),
            restarts_f=np.array(restarts_f),
            settings=s,
            warnings=list(problem.warnings),
            at_bound=[name for name, *_ in at_bound],
            objective_value=float(values[0]),
            nominal_objective_value=float(values[1]),
            seconds=dict(tally.seconds),
            interrupted_stage=stage,
            **report,
        )

    def _floor_blocks(self, problem: Problem) -> np.ndarray:
        """Per floor, how many of the jackknife's stretches of the drive hold scans taken on
        it (all of them when the spread is not a jackknife)."""
        s = self.settings
        floors = len(problem.space.floors)
        if not s.jackknife:
            return np.full(floors, MIN_BLOCKS)
        sample = np.clip(problem.scans.sample, 0, len(problem.floor_of_interval) - 1)
        floor_of_scan = problem.floor_of_interval[sample]
        counts = np.zeros(floors, dtype=np.int64)
        for block in problem.time_blocks(s.spread_blocks):
            counts[np.unique(floor_of_scan[block])] += 1
        return counts

    @staticmethod
    def _determination(
        space: ParameterSpace, objective: Objective, x: np.ndarray, value: float,
        spread: np.ndarray, at_bound: set[str], tally: Tally, floor_blocks: np.ndarray,
    ) -> dict[str, Determination]:  # fmt: skip
        """Per parameter: its spread as a fraction of its range, and how much the objective
        falls when it alone moves FLAT_STEP of its range either way (within the bounds); a
        fixed parameter (min = max) is not probed."""
        width = space.width
        free = np.flatnonzero(~space.fixed)
        probes = []
        for i in free:
            for sign in (-1.0, 1.0):
                p = x.copy()
                p[i] = np.clip(x[i] + sign * FLAT_STEP * width[i], space.lower[i], space.upper[i])
                probes.append(p)
        # Each floor's translation scale: both radii times k, the separation too (l / k),
        # k = 1 +- FLAT_STEP of the radii's range: the same turns, k times the travel.
        radius = [WHEEL_KEYS.index(k) for k in ("left_radius", "right_radius")]
        scale_probes = []
        steps = []
        for f in range(len(space.floors)):
            rows = [f * len(WHEEL_KEYS) + r for r in radius]
            step = float(FLAT_STEP * np.mean(width[rows]) / np.mean(x[rows]))
            steps.append(step)
            scale_probes += [np.clip(scaled(space, x, k, f), space.lower, space.upper)
                             for k in (1.0 - step, 1.0 + step)]  # fmt: skip
        values = np.asarray(objective(np.array(probes + scale_probes))).reshape(-1, 2).max(axis=1)
        falls = value - values[:len(free)]
        scale_falls = value - values[len(free):]
        fall = dict(zip(free.tolist(), falls, strict=True))
        tally.done += len(probes) + len(scale_probes)
        scale = abs(value) if value else 1.0
        out = {}
        for i, name in enumerate(space.names):
            if i not in fall:  # fixed by the config: nothing to determine
                out[name] = Determination(math.nan, math.nan, False, fixed=True)
                continue
            floor = i // len(WHEEL_KEYS) if i < space.wheel_slice.stop else None
            blocks = int(floor_blocks[floor]) if floor is not None else MIN_BLOCKS
            wheel_key = WHEEL_KEYS[i % len(WHEEL_KEYS)] if floor is not None else ""
            on_scale = floor is not None and wheel_key != "inv_separation"
            out[name] = Determination(
                float(spread[i] / width[i]), float(fall[i] / scale), name in at_bound, blocks,
                scale_drop=float(scale_falls[floor] / scale) if on_scale else math.nan,
                scale_step=steps[floor] if on_scale else math.nan,
            )
        return out

    @staticmethod
    def _run(
        space: FreeSpace, searched: Objective, refined: Objective | None,
        restart: int, tally: Tally, runs: list[Run], s: CalibrationSettings,
    ) -> None:  # fmt: skip
        """One restart, appended to ``runs`` once its swarm has ended: the swarm's search
        of ``searched``, then (with ``refined``) the refinement from its best."""
        result, personal_bests = swarm_search(space, searched, s, restart, tally)
        tally.lap("swarm")
        run = Run(result, personal_bests)
        runs.append(run)
        if refined is not None:
            run.refinement = refine(space, refined, result.u, s.refine_evaluations,
                                    s.seed + restart, s.refine_sigma, restart=restart,
                                    tally=tally)  # fmt: skip
            tally.lap("refine")

    @staticmethod
    def _history(
        trace: list[TracePoint], information: MapObjective,
        spread: Sequence[list[TracePoint]] = (), most: int = 60,
    ) -> list[dict[str, Any]]:  # fmt: skip
        """Generations (swarm) then iterations (refine) of one run, with the I(m) of the best
        at HISTORY_MAPS evenly spaced entries and the last of them (``None`` elsewhere: each
        costs a map of the reported scans); then the iterations of the spread's
        half-samples (``spread``, one trace each; stage "spread", ``half_sample`` 1-based,
        I(m) ``None``: each half-sample's best is of its own scans, not the result).

        ``best`` and ``mean`` are the optimised objective's values; for the paper's
        preset that is I(m) itself. Long refinements are thinned to ``most`` entries, and
        the spread to about ``most`` (every half-sample's first and last kept).
        """
        swarm = [t for t in trace if t.stage == "swarm"]
        refined = [t for t in trace if t.stage == "refine"]
        if len(refined) > most:
            keep = np.unique(np.linspace(0, len(refined) - 1, most).round().astype(int))
            refined = [refined[k] for k in keep]
        entries = swarm + refined
        mapped = set(np.linspace(0, len(entries) - 1, HISTORY_MAPS).round().astype(int).tolist())
        history = []
        cache: dict[bytes, float] = {}
        for k, t in enumerate(entries):
            key = t.x.tobytes()
            if k in mapped and key not in cache:
                cache[key] = information.information(t.x)
            mi = cache.get(key) if k in mapped else None
            history.append({"generation": k + 1, "stage": t.stage, "best": t.best,
                            "mean": t.mean, "evaluations": t.evaluations,
                            "map_information": mi})  # fmt: skip
        each = max(2, most // max(1, len(spread)))  # entries kept of every half-sample
        for half, points in enumerate(spread):
            keep = np.unique(np.linspace(0, len(points) - 1, each).round().astype(int))
            for k in keep.tolist() if points else []:
                t = points[k]
                history.append({"generation": len(history) + 1, "stage": "spread",
                                "best": t.best, "mean": t.mean, "evaluations": t.evaluations,
                                "map_information": None, "half_sample": half + 1})  # fmt: skip
        return history


def _fixed_config(calibration: Calibration) -> RobotConfig:
    """A robot config whose bounds are the point ``calibration``."""
    if not calibration.floors or not calibration.lasers:
        raise ParamsError(f"Could not use calibration {calibration.source}: "
                          "needs at least one floor and one laser")  # fmt: skip
    floors = {f: {k: (v, v) for k, v in zip(WHEEL_KEYS, w.values(), strict=True)}
              for f, w in calibration.floors.items()}  # fmt: skip
    lasers = {j: {k: (v, v) for k, v in p.to_dict().items()}
              for j, p in calibration.lasers.items()}  # the time offset too, when it has one
    return RobotConfig(next(iter(floors.values())), floors, lasers, {}, calibration.source)


def evaluate_params(
    session: Session, calibration: Calibration, settings: CalibrationSettings
) -> CalibrationResult:
    """The map and I(m) of ``session`` built with fixed parameters (no optimisation)."""
    start = time.perf_counter()
    problem = report_problem(build_problem(session, _fixed_config(calibration), settings))
    x = problem.space.vector(calibration)
    objective = MapObjective(problem, threads=settings.threads)
    counts = objective.map(x)
    return CalibrationResult(
        problem=problem,
        x=x,
        map_information=objective.information(x),
        evaluations=1,
        elapsed_s=time.perf_counter() - start,
        history=[],
        spread=np.zeros_like(x),
        restarts_x=x[None],
        restarts_f=np.array([np.nan]),
        grid_counts=counts,
        trajectory=trajectory(problem, x),
        scan_poses=objective.scan_poses(x),
        settings=settings,
        warnings=list(problem.warnings),
    )
