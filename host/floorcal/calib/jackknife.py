"""The calibration's spread: how well the log determines every parameter.

:func:`parameter_spread` is, with refinement, the balanced half-sample jackknife over
stretches of the drive (the refinement repeated on each half-sample of them), with
restarts the variance of the restarts' results added to it; without the jackknife
the restarts' standard deviation, or with one swarm alone that of its personal
bests.

Stretches of the drive, unlike interleaved scans, each carry their own wheel slip
and drift, so the spread of the half-samples' estimates t_s measures how much the
result depends on the drive. Leaving out half of the stretches (the delete-d
jackknife with d = n / 2, balanced as in balanced repeated replication) and not one
stretch: the objective is rough at the scale of the standard error (its 1 cm splat
cells), so every re-optimisation lands a little off its own optimum, and the
delete-one formula multiplies that by K - 1 (on ten simulated sessions its spread
was 3-4 times the errors, growing with K). With halves the standard error is
sqrt(mean_s (t_s - mean t)^2), the landing error counted once; the delete-d
jackknife is also the one that holds for non-smooth estimators (Shao and Wu, 1989).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from floorcal.calib.config import CalibrationSettings
from floorcal.calib.covariance import widened
from floorcal.calib.objectives import objective_for
from floorcal.calib.problem import Problem
from floorcal.calib.refine import refine as cma_refine
from floorcal.calib.stage import Run, StageResult, Tally, TracePoint

# The jackknife's refinements start at the optimum and move by about the standard error:
# a smaller first step than the refinement's lets them converge within their budget. They
# start with the shape (not the size) of the refinement's last search distribution, never
# narrower than the isotropic step: on a long drive the optimum lies in a long valley
# (laser x against the time offset, laser y), along which an isotropic step of this size
# does not get far in 600 evaluations; a shape narrower than it across the valley left
# some of them where they started.
SPREAD_SIGMA = 0.25

PEAK_SPREADS = 2.0
"""Restarts further apart in a parameter than this many jackknife spreads ended on different
peaks of the objective: the restarts' span, not their standard deviation, joins the spread."""

Refine = Callable[..., StageResult]
"""What runs a half-sample's refinement: :func:`floorcal.calib.refine.refine`'s signature."""


def parameter_spread(
    problem: Problem,
    runs: Sequence[Run],
    x: np.ndarray,
    settings: CalibrationSettings,
    tally: Tally | None = None,
    refine: Refine = cma_refine,
    traces: list[list[TracePoint]] | None = None,
    parts: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    """The spread of every parameter of the result ``x`` (the best of ``runs``), in the
    parameters' units.

    With ``settings.jackknife``: the jackknife over the refinement's scans
    (``problem``): ``refine`` run from ``x`` on each of the half-samples of
    ``settings.spread_blocks`` consecutive stretches of the drive that balanced
    repeated replication picks (the rows of a Hadamard matrix but the first, and
    their complements), ``settings.spread_evaluations`` each, with a step of
    :data:`SPREAD_SIGMA` times the refinement's and the shape of the best run's last
    search covariance (:func:`~floorcal.calib.covariance.widened`); with restarts,
    the variance of the restarts' results is added to its square (where the optimum
    lands is part of the uncertainty). Without the jackknife: the restarts' standard
    deviation; with one swarm alone, the standard deviation of its personal bests.
    The half-samples' refinements are reported to ``tally`` as stage "spread", and
    their traces (one list per half-sample, in order) appended to ``traces`` if given;
    ``parts``, if given, gets the jackknife's and the restarts' terms.
    """
    tally = Tally() if tally is None else tally
    s = settings
    space = problem.space.free  # the runs' points are of its cube; fixed parameters: spread 0
    results = np.array([space.from_unit(run.result.u) for run in runs])
    between = results.std(axis=0, ddof=1) if len(runs) > 1 else np.zeros(problem.space.size)
    if s.jackknife:
        best = runs[int(np.argmax([run.result.value for run in runs]))].refinement
        shape = best.shape if best is not None else None
        jackknife = _block_spread(problem, space.to_unit(x), s, tally, refine, shape,
                                  [] if traces is None else traces)
        # Restarts on different peaks (further apart than PEAK_SPREADS jackknife spreads):
        # which of them is highest is not a normal draw, so their whole span counts.
        span = np.ptp(results, axis=0) if len(runs) > 1 else between
        between = np.where(span > PEAK_SPREADS * jackknife, span, between)
        if parts is not None:
            parts.update(jackknife=jackknife, restarts=between)
        return np.sqrt(jackknife**2 + between**2)
    if s.restarts > 1:
        return between
    # One swarm, no refinement: the spread of its personal bests (how flat the peak is).
    return space.from_unit(runs[0].personal_bests).std(axis=0, ddof=1)


def _block_spread(
    problem: Problem, u: np.ndarray, settings: CalibrationSettings, tally: Tally,
    refine: Refine, shape: np.ndarray | None, traces: list[list[TracePoint]],
) -> np.ndarray:  # fmt: skip
    """The balanced half-sample jackknife: the refinement repeated from ``u`` on each
    half of the drive that :func:`_half_samples` picks from ``spread_blocks``
    consecutive stretches, each starting with the shape of ``shape`` (the
    refinement's last search covariance); sqrt(mean_s (t_s - mean t)^2). Each
    refinement's trace is appended to ``traces``."""
    s = settings
    space = problem.space.free
    start = None if shape is None else widened(shape)
    blocks = problem.time_blocks(s.spread_blocks)
    halves = _half_samples(len(blocks))
    estimates = []
    for k, keep in enumerate(halves):
        out = np.any([b for b, kept in zip(blocks, keep, strict=True) if not kept], axis=0)
        rest = problem.leave_out(out)
        result = refine(space, objective_for(rest, s), u, s.spread_evaluations,
                        s.seed + 1000 + k, s.refine_sigma * SPREAD_SIGMA, shape=start,
                        until_stalled=False, stage="spread", restart=0, tally=tally)  # fmt: skip
        estimates.append(space.from_unit(result.u))
        traces.append(result.trace)
    t = np.array(estimates)
    return np.sqrt(((t - t.mean(axis=0)) ** 2).mean(axis=0))


def _half_samples(blocks: int) -> np.ndarray:
    """Balanced half-samples of ``blocks`` (a power of 2): the rows of a Hadamard matrix
    but the first, and their complements, as masks of the blocks kept."""
    from scipy.linalg import hadamard

    rows = hadamard(blocks)[1:] > 0
    return np.vstack([rows, ~rows])
