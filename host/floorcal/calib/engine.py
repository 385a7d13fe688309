"""The calibration: configure a :class:`Calibrator`, then ``fit(session)``.

The problem is built once from the session; every stage takes its scans from
it (:meth:`Problem.subset`). Per restart, :meth:`Calibrator._search` maximises
the objective over the parameter box with SPSO-2011 in the unit cube (each
parameter scaled by its bounds, so the swarm's isotropic moves treat every
parameter alike), then :meth:`Calibrator._refine` runs CMA-ES from the swarm's
best over more scans (pycma, Hansen's implementation, with its default bound
handling) until it stalls. :meth:`Calibrator._spread` gives the spread of every
parameter: from the balanced half-sample jackknife over stretches of the drive
(:meth:`Calibrator._block_spread`), from independent restarts, or from the swarm's
personal bests. Every stage's wall time is in the result's ``seconds``.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from floorcal.calib.config import CalibrationSettings, RobotConfig
from floorcal.calib.objective import MapObjective
from floorcal.calib.objectives import OBJECTIVES, Objective
from floorcal.calib.observability import summarise_motion
from floorcal.calib.problem import (
    AT_BOUND_FRACTION,
    ParameterSpace,
    Problem,
    build_problem,
    scan_step_for,
)
from floorcal.calib.spso import SPSO2011, GenerationStats
from floorcal.log.session import Session
from floorcal.robot.calibration import LASER_KEYS, TIME_OFFSET, WHEEL_KEYS, Calibration, ParamsError
from floorcal.robot.integrator import integrate

# The jackknife's refinements start at the optimum and move by about the standard error:
# a smaller first step than the refinement's lets them converge within their budget. They
# start with the shape (not the size) of the refinement's last search distribution, never
# narrower than the isotropic step: on a long drive the optimum lies in a long valley
# (laser x against the time offset, laser y), along which an isotropic step of this size
# does not get far in 600 evaluations; a shape narrower than it across the valley left
# some of them where they started.
SPREAD_SIGMA = 0.25


@dataclass
class Progress:
    """What a progress display gets after every generation (swarm) or iteration (refine)."""

    stage: str  # "swarm", "refine", "spread" or "checks" (the nominal point and the checks)
    restart: int
    restarts: int
    generation: int  # 1-based within the stage
    generations: int  # 0 when the stage has no fixed count
    best: float
    mean: float
    evaluations: int  # so far, all stages
    total_evaluations: int  # planned, all stages
    elapsed_s: float
    objective: str = "map_information"  # what best and mean are values of


@dataclass(frozen=True)
class TracePoint:
    """The state after one generation (swarm) or iteration (refine) of a run."""

    stage: str  # "swarm", "refine" or "spread"
    best: float  # objective value of the best so far
    mean: float  # mean objective value of the generation's candidates
    evaluations: int  # so far, all stages
    x: np.ndarray  # parameters of the best so far


@dataclass
class StageResult:
    """The outcome of one optimiser run, in the unit cube of the bounds."""

    u: np.ndarray  # best point
    value: float  # objective value at u
    evaluations: int
    trace: list[TracePoint]
    shape: np.ndarray | None = None  # CMA-ES: its last search covariance, unit cube


@dataclass
class Run:
    """One restart: the swarm's search, then (with refinement) CMA-ES from its best."""

    search: StageResult
    personal_bests: np.ndarray  # (swarm size, D) the swarm's personal bests, unit cube
    refinement: StageResult | None = None

    @property
    def result(self) -> StageResult:
        return self.refinement or self.search

    @property
    def trace(self) -> list[TracePoint]:
        return self.search.trace + (self.refinement.trace if self.refinement else [])


@dataclass
class CalibrationResult:
    problem: Problem
    x: np.ndarray  # best parameter vector
    map_information: float
    evaluations: int
    elapsed_s: float
    history: list[dict[str, Any]]  # best restart's generations: generation (1-based), best, mean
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

    @property
    def undetermined(self) -> list[str]:
        """Names of the parameters the log does not determine."""
        return [name for name, d in self.determination.items() if not d.determined]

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
"""A floor seen in fewer of the jackknife's stretches than this is not determined: leaving
out the one stretch that holds it says nothing about how well the others would."""

FLAT_STEP = 0.1  # fraction of a parameter's search range probed either side of the result
FLAT_DROP = 1e-3  # relative fall of the objective over FLAT_STEP below which it is flat
HISTORY_MAPS = 8  # history entries (evenly spaced, and the last) whose I(m) is computed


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

    @property
    def determined(self) -> bool:
        return (self.spread_fraction <= UNDETERMINED_FRACTION and self.blocks >= MIN_BLOCKS
                and self.objective_drop >= FLAT_DROP and not self.at_bound)  # fmt: skip

    def reasons(self) -> list[str]:
        """Why it is not determined, apart from the bound (warned about on its own)."""
        out = []
        if not self.spread_fraction <= UNDETERMINED_FRACTION:
            out.append(f"its spread is {100 * self.spread_fraction:.0f} % of its search range "
                       f"(more than {100 * UNDETERMINED_FRACTION:g} %)")  # fmt: skip
        if self.blocks < MIN_BLOCKS:
            out.append(f"its floor is seen in only {self.blocks} of the stretches of the drive "
                       f"its spread is measured over (fewer than {MIN_BLOCKS})")  # fmt: skip
        if not self.objective_drop >= FLAT_DROP:
            out.append(f"the objective falls by only {100 * self.objective_drop:.2g} % "
                       f"{100 * FLAT_STEP:g} % of its range either side (less than "
                       f"{100 * FLAT_DROP:g} %)")  # fmt: skip
        return out


def trajectory(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Robot pose at every wheel sample for the parameter vector ``x``, (N + 1, 3)."""
    return integrate(problem.dphi, problem.floor_of_interval, problem.space.wheel_params(x))


class _Tally:
    """Evaluations done over all stages, and the progress display they feed."""

    def __init__(
        self,
        callback: Callable[[Progress], None] | None,
        settings: CalibrationSettings,
        total: int,
        start: float,
    ) -> None:
        self.callback = callback
        self.settings = settings
        self.total = total
        self.start = start
        self.done = 0
        self.seconds: dict[str, float] = {}  # per stage, in the order they ran
        self._lap = start

    def lap(self, stage: str) -> None:
        """Count the time since the last lap (or the start) to ``stage``."""
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self._lap
        self._lap = now

    def report(
        self, stage: str, restart: int, step: int, steps: int, best: float, mean: float,
        evaluations: int,
    ) -> None:  # fmt: skip
        if self.callback is None:
            return
        s = self.settings
        self.callback(Progress(stage, restart + 1, s.restarts, step, steps, best, mean,
                               evaluations, self.total, time.perf_counter() - self.start,
                               s.objective))  # fmt: skip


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
        problem = build_problem(session, self.config, self.settings)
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

    def _objective(self, problem: Problem) -> Objective:
        return OBJECTIVES[self.settings.objective].make(problem, threads=self.settings.threads)

    def _planned_evaluations(self, size: int) -> int:
        """Evaluations planned over all stages for ``size`` parameters (a stage may stop
        early)."""
        s = self.settings
        swarm = s.restarts * s.generations * s.swarm_size
        refine = s.restarts * s.refine_evaluations
        spread = 2 * (s.spread_blocks - 1) * s.spread_evaluations if s.jackknife else 0
        checks = 2 + 2 * size  # the result and the nominal point, then two probes each
        return swarm + refine + spread + checks

    def fit(self, session: Session) -> CalibrationResult:
        """Calibrate ``session``; its errors and warnings name ``session.source``."""
        start = time.perf_counter()
        s = self.settings
        problem = self.prepare(session)
        tally = _Tally(self.progress, s, self._planned_evaluations(problem.space.size), start)
        search = self._objective(problem)
        refine_problem = problem.refinement()
        refine = self._objective(refine_problem) if s.refine_evaluations else None
        tally.lap("prepare")
        runs = [self._run(problem.space, search, refine, r, tally) for r in range(s.restarts)]
        best = int(np.argmax([run.result.value for run in runs]))
        restarts_x = np.array([problem.space.from_unit(run.result.u) for run in runs])
        x = restarts_x[best]
        spread = self._spread(refine_problem, runs, x, tally)
        tally.lap("spread")
        at_bound = problem.space.at_bound(x)
        for name, value, side, bound in at_bound:
            problem.warn(
                f"{name} = {value:.6g} ended within {100 * AT_BOUND_FRACTION:g} % of its search "
                f"range of its {side} bound {bound:g}: the optimum may lie outside the bounds "
                "(widen them and calibrate again) or the log may not determine it"
            )
        final = refine if refine is not None else search
        nominal = problem.space.nominal_point
        values = final(np.stack([x, nominal]))
        tally.done += 2
        determination = self._determination(problem.space, final, x, float(values[0]), spread,
                                            {name for name, *_ in at_bound}, tally,
                                            self._floor_blocks(refine_problem))  # fmt: skip
        # The last progress report counts the nominal point and the checks too.
        tally.report("checks", 0, 1, 1, float(values[0]), float(values[0]), tally.done)
        for name, d in determination.items():
            if d.reasons():
                problem.warn(f"{name} is not determined by the log: {' and '.join(d.reasons())}")
        tally.lap("checks")

        report = report_problem(problem)
        information = MapObjective(report, threads=s.threads)
        grid_counts = information.map(x)
        history = self._history(runs[best].trace, information)
        map_information = information.information(x)
        nominal_map_information = information.information(nominal)
        scan_poses = information.scan_poses(x)
        tally.lap("report")
        return CalibrationResult(
            problem=report,
            x=x,
            map_information=map_information,
            evaluations=tally.done,
            elapsed_s=time.perf_counter() - start,
            history=history,
            spread=spread,
            restarts_x=restarts_x,
            restarts_f=np.array([run.result.value for run in runs]),
            grid_counts=grid_counts,
            trajectory=trajectory(report, x),
            scan_poses=scan_poses,
            settings=s,
            warnings=list(problem.warnings),
            at_bound=[name for name, *_ in at_bound],
            objective_value=float(values[0]),
            nominal_objective_value=float(values[1]),
            nominal_map_information=nominal_map_information,
            determination=determination,
            seconds=dict(tally.seconds),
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
        spread: np.ndarray, at_bound: set[str], tally: _Tally, floor_blocks: np.ndarray,
    ) -> dict[str, Determination]:  # fmt: skip
        """Per parameter: its spread as a fraction of its range, and how much the objective
        falls when it alone moves FLAT_STEP of its range either way (within the bounds)."""
        width = space.width
        probes = []
        for i in range(space.size):
            for sign in (-1.0, 1.0):
                p = x.copy()
                p[i] = np.clip(x[i] + sign * FLAT_STEP * width[i], space.lower[i], space.upper[i])
                probes.append(p)
        fall = value - np.asarray(objective(np.array(probes))).reshape(space.size, 2).max(axis=1)
        tally.done += len(probes)
        scale = abs(value) if value else 1.0
        out = {}
        for i, name in enumerate(space.names):
            if width[i] == 0:  # fixed by the config (min = max): nothing to determine
                out[name] = Determination(0.0, math.inf, False)
                continue
            floor = i // len(WHEEL_KEYS) if i < space.wheel_slice.stop else None
            blocks = int(floor_blocks[floor]) if floor is not None else MIN_BLOCKS
            out[name] = Determination(float(spread[i] / width[i]), float(fall[i] / scale),
                                      name in at_bound, blocks)  # fmt: skip
        return out

    def _run(
        self, space: ParameterSpace, search: Objective, refine: Objective | None, restart: int,
        tally: _Tally,
    ) -> Run:  # fmt: skip
        s = self.settings
        result, personal_bests = self._search(space, search, restart, tally)
        tally.lap("swarm")
        run = Run(result, personal_bests)
        if refine is not None:
            run.refinement = self._refine(
                space, refine, result.u, s.refine_evaluations, s.seed + restart, "refine",
                restart, tally,
            )  # fmt: skip
            tally.lap("refine")
        return run

    def _search(
        self, space: ParameterSpace, objective: Objective, restart: int, tally: _Tally
    ) -> tuple[StageResult, np.ndarray]:
        """SPSO-2011 in the unit cube; its result and the swarm's personal bests."""
        s = self.settings
        base = tally.done

        def on_generation(g: GenerationStats) -> None:
            tally.report("swarm", restart, g.generation + 1, s.generations, g.best, g.mean,
                         base + g.evaluations)  # fmt: skip

        optimiser = SPSO2011(
            np.zeros(space.size),
            np.ones(space.size),
            swarm_size=s.swarm_size,
            informants=s.informants,
            seed=s.seed + restart,
            asynchronous=s.asynchronous,
        )
        swarm = optimiser.maximise(
            lambda us: objective(space.from_unit(us)), s.generations, callback=on_generation
        )
        tally.done += swarm.evaluations
        trace = [TracePoint("swarm", g.best, g.mean, base + g.evaluations,
                            space.from_unit(g.best_x)) for g in swarm.history]  # fmt: skip
        return StageResult(swarm.best_x, swarm.best_f, swarm.evaluations, trace), swarm.pbest_x

    def _refine(
        self, space: ParameterSpace, objective: Objective, u0: np.ndarray, evaluations: int,
        seed: int, stage: str, restart: int, tally: _Tally, sigma: float | None = None,
        shape: np.ndarray | None = None,
    ) -> StageResult:  # fmt: skip
        """CMA-ES from ``u0`` in the unit cube: whole populations (each evaluated as one
        batch) while they fit in ``evaluations`` and pycma's stopping rules allow.

        With ``shape`` (a covariance of determinant 1, e.g. an earlier run's last) the
        search starts with that covariance: CMA-ES works on ``z`` with ``u = u0 + A z``
        (``A A^T = shape``), points outside the cube evaluated at their nearest point
        inside it. Its result has the run's last covariance as its ``shape``.
        """
        cma = _import_cma()

        rng = np.random.default_rng(seed)
        start = np.clip(u0, 0.0, 1.0)
        mix = _square_root(shape) if shape is not None else None

        def to_unit(z: np.ndarray) -> np.ndarray:
            return z if mix is None else np.clip(start + z @ mix.T, 0.0, 1.0)

        options = {
            "bounds": [0.0, 1.0] if mix is None else [None, None],
            # Samples from a generator of the run's own: with cma's "seed" option it would
            # reseed numpy's global generator (and take seed 0 for "from the clock").
            "seed": np.nan,
            "randn": lambda lam, n: rng.standard_normal((lam, n)),
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,  # no outcmaes/ files
        }
        z0 = u0 if mix is None else np.zeros_like(start)
        es = cma.CMAEvolutionStrategy(z0, sigma or self.settings.refine_sigma, options)
        steps = max(1, evaluations // es.popsize)
        base = tally.done
        used = 0
        best_u, best = start, -math.inf
        trace: list[TracePoint] = []
        stalls = stage == "refine"  # the jackknife's short runs use their whole budget
        while used + es.popsize <= evaluations and not es.stop():
            if stalls and _stalled(trace):
                break
            samples = np.array(es.ask())
            candidates = to_unit(samples)
            values = np.asarray(objective(space.from_unit(candidates)), dtype=np.float64)
            values = np.where(np.isnan(values), -np.inf, values)
            es.tell(list(samples), list(-values))  # cma minimises
            used += len(candidates)
            k = int(np.argmax(values))
            if values[k] > best:
                best, best_u = float(values[k]), candidates[k].copy()
            finite = values[np.isfinite(values)]
            mean = float(finite.mean()) if finite.size else math.nan
            trace.append(TracePoint(stage, best, mean, base + used, space.from_unit(best_u)))
            tally.report(stage, restart, len(trace), steps, best, mean, base + used)
        tally.done += used
        return StageResult(best_u, best, used, trace, _last_shape(es, mix))

    def _spread(
        self, problem: Problem, runs: list[Run], x: np.ndarray, tally: _Tally
    ) -> np.ndarray:
        """Per parameter: with refinement, the block jackknife over the refinement's scans
        (``problem``) of the best run, and with restarts the variance of the restarts'
        results added to its square (where the optimum lands is part of the
        uncertainty); without the jackknife, the restarts' standard deviation; with one
        swarm alone, the standard deviation of its personal bests."""
        s = self.settings
        space = problem.space
        results = np.array([space.from_unit(run.result.u) for run in runs])
        between = results.std(axis=0, ddof=1) if s.restarts > 1 else np.zeros(space.size)
        if s.jackknife:
            best = runs[int(np.argmax([run.result.value for run in runs]))].refinement
            shape = best.shape if best is not None else None
            jackknife = self._block_spread(problem, space.to_unit(x), tally, shape)
            return np.sqrt(jackknife**2 + between**2)
        if s.restarts > 1:
            return between
        # One swarm, no refinement: the spread of its personal bests (how flat the peak is).
        return space.from_unit(runs[0].personal_bests).std(axis=0, ddof=1)

    def _block_spread(
        self, problem: Problem, u: np.ndarray, tally: _Tally, shape: np.ndarray | None = None
    ) -> np.ndarray:
        """Balanced half-sample jackknife over time: the refinement repeated from ``u``
        on each half of the drive that :func:`half_samples` picks from ``spread_blocks``
        consecutive stretches, each starting with the shape of ``shape`` (the
        refinement's last search covariance).

        Stretches of the drive, unlike interleaved scans, each carry their own wheel
        slip and drift, so the spread of the estimates t_s measures how much the result
        depends on the drive. Leaving out half (the delete-d jackknife with d = n / 2,
        balanced as in balanced repeated replication) and not one stretch: the objective
        is rough at the scale of the standard error (its 1 cm splat cells), so every
        re-optimisation lands a little off its own optimum, and the delete-one formula
        multiplies that by K - 1 (on ten simulated sessions its spread was 3-4 times
        the errors, growing with K). With halves the standard error is
        sqrt(mean_s (t_s - mean t)^2), the landing error counted once; the delete-d
        jackknife is also the one that holds for non-smooth estimators (Shao and Wu,
        1989).
        """
        s = self.settings
        space = problem.space
        start = None if shape is None else widened(shape)
        blocks = problem.time_blocks(s.spread_blocks)
        halves = half_samples(len(blocks))
        estimates = []
        for k, keep in enumerate(halves):
            out = np.any([b for b, kept in zip(blocks, keep, strict=True) if not kept], axis=0)
            rest = problem.leave_out(out)
            result = self._refine(space, self._objective(rest), u, s.spread_evaluations,
                                  s.seed + 1000 + k, "spread", 0, tally,
                                  s.refine_sigma * SPREAD_SIGMA, start)  # fmt: skip
            estimates.append(space.from_unit(result.u))
        t = np.array(estimates)
        return np.sqrt(((t - t.mean(axis=0)) ** 2).mean(axis=0))

    @staticmethod
    def _history(
        trace: list[TracePoint], information: MapObjective, most: int = 60
    ) -> list[dict[str, Any]]:
        """Generations (swarm) then iterations (refine) of one run, with the I(m) of the best
        at HISTORY_MAPS evenly spaced entries and the last (``None`` elsewhere: each costs a
        map of the reported scans).

        ``best`` and ``mean`` are the optimised objective's values; for the paper's
        preset that is I(m) itself. Long refinements are thinned to ``most`` entries.
        """
        swarm = [t for t in trace if t.stage == "swarm"]
        refine = [t for t in trace if t.stage == "refine"]
        if len(refine) > most:
            keep = np.unique(np.linspace(0, len(refine) - 1, most).round().astype(int))
            refine = [refine[k] for k in keep]
        entries = swarm + refine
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
        return history


STALL_EVALUATIONS = 300
STALL_RISE = 1e-5
"""A refinement whose best rose by less than this fraction over its last STALL_EVALUATIONS
evaluations stops: on the ten simulated sessions no session's worst wheel error moved by
more than 0.005 % against running on to the budget or a 1e-6 rise (docs/calibration.md,
"Speed of the default preset")."""


def _stalled(trace: list[TracePoint]) -> bool:
    """Whether the CMA-ES run of ``trace`` (its iterations so far) has stalled."""
    if not trace:
        return False
    last = trace[-1]
    if last.evaluations - trace[0].evaluations < STALL_EVALUATIONS:
        return False
    back = next(t for t in reversed(trace)
                if last.evaluations - t.evaluations >= STALL_EVALUATIONS)  # fmt: skip
    return last.best - back.best < STALL_RISE * abs(last.best)


# What pycma imports for features the refinement does not use: scipy.stats for its
# surrogate models' rank correlation, pyplot for its plots. Both are optional to it (a
# pure-Python rank correlation, no cma.plot) and cost 0.5 s of every refining command.
_CMA_UNUSED = ("scipy.stats", "matplotlib.pyplot")


def _import_cma() -> Any:
    """pycma, imported without what it does not need here: only when a calibration refines,
    and without scipy.stats and pyplot unless something else imported them already. The
    block lasts for the import only; they stay importable for everyone else."""
    if "cma" in sys.modules:
        return sys.modules["cma"]
    blocked = [name for name in _CMA_UNUSED if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # type: ignore[assignment]  # import raises ImportError
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Could not import matplotlib.pyplot"
            import cma
    finally:
        for name in blocked:
            if sys.modules.get(name, ...) is None:
                del sys.modules[name]
    return cma


def half_samples(blocks: int) -> np.ndarray:
    """Balanced half-samples of ``blocks`` (a power of 2): the rows of a Hadamard matrix
    but the first, and their complements, as masks of the blocks kept."""
    from scipy.linalg import hadamard

    rows = hadamard(blocks)[1:] > 0
    return np.vstack([rows, ~rows])


def _last_shape(es: Any, mix: np.ndarray | None) -> np.ndarray | None:
    """The search distribution's covariance CMA-ES ended with (sigma^2 C), in the unit
    cube (``None`` if it is not positive definite)."""
    cov = es.sigma**2 * np.asarray(es.sm.covariance_matrix, dtype=np.float64)
    if mix is not None:
        cov = mix @ cov @ mix.T
    sign, logdet = np.linalg.slogdet(cov)
    return cov if sign > 0 and np.isfinite(logdet) else None


def _square_root(cov: np.ndarray, condition: float = 1e8) -> np.ndarray:
    """The Cholesky factor A of ``cov`` (A A^T = cov); a covariance more ill-conditioned
    than ``condition`` first gets its eigenvalues raised to 1/``condition`` of the
    largest (a nearly singular one would leave some directions unreachable)."""
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    if values.min() < values.max() / condition:
        values = np.maximum(values, values.max() / condition)
        cov = (vectors * values) @ vectors.T
    return np.linalg.cholesky(cov)


def widened(cov: np.ndarray) -> np.ndarray:
    """``cov``'s shape (scaled to determinant 1) with every variance below 1 raised to 1:
    as long as ``cov`` along its long axes, never narrower than the unit sphere."""
    values, vectors = np.linalg.eigh(unit_determinant(0.5 * (cov + cov.T)))
    return (vectors * np.maximum(values, 1.0)) @ vectors.T


def unit_determinant(cov: np.ndarray) -> np.ndarray:
    """``cov`` scaled to determinant 1: its shape, without its size."""
    return cov / math.exp(np.linalg.slogdet(cov)[1] / len(cov))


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
