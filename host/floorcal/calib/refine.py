"""The calibration's refinement: CMA-ES from a point, until it stalls or its budget ends.

:func:`refine` runs pycma (Hansen's implementation, with its default bound handling)
in the unit cube of the bounds; the calibration runs it from the swarm's best over
more scans, and the jackknife (:mod:`floorcal.calib.jackknife`) from the result on
each half-sample of the drive. pycma is imported on the first refinement only.
"""

from __future__ import annotations

import math
import sys
import warnings
from typing import Any

import numpy as np

from floorcal.calib.covariance import square_root
from floorcal.calib.objectives import Objective
from floorcal.calib.problem import SearchSpace
from floorcal.calib.stage import StageResult, Tally, TracePoint

STALL_EVALUATIONS = 300
STALL_RISE = 1e-5
"""A refinement whose best rose by less than this fraction over its last STALL_EVALUATIONS
evaluations stops: on the ten simulated sessions no session's worst wheel error moved by
more than 0.005 % against running on to the budget or a 1e-6 rise (docs/calibration.md,
"Speed of the default preset")."""


def refine(
    space: SearchSpace,
    objective: Objective,
    u0: np.ndarray,
    evaluations: int,
    seed: int,
    sigma: float,
    *,
    shape: np.ndarray | None = None,
    until_stalled: bool = True,
    stage: str = "refine",
    restart: int = 0,
    tally: Tally | None = None,
) -> StageResult:
    """Maximise ``objective`` with CMA-ES from ``u0`` in the unit cube of ``space``, with
    step ``sigma``: whole populations (each evaluated as one batch) while they fit in
    ``evaluations`` and pycma's stopping rules allow, and (``until_stalled``) until
    the best rose by less than :data:`STALL_RISE` over the last
    :data:`STALL_EVALUATIONS` evaluations. Samples come from a generator seeded
    ``seed``. Every iteration is reported to ``tally`` as ``stage`` of restart
    ``restart``, and its evaluations counted there.

    With ``shape`` (a covariance of determinant 1, e.g. an earlier run's last) the
    search starts with that covariance: CMA-ES works on ``z`` with ``u = u0 + A z``
    (``A A^T = shape``), points outside the cube evaluated at their nearest point
    inside it.

    Returns the best point found (unit cube), its value, the evaluations used, one
    trace point an iteration, and as its ``shape`` the run's last search covariance
    (unit cube; ``None`` if it is not positive definite).
    """
    tally = Tally() if tally is None else tally
    tally.stage, tally.restart = stage, restart
    cma = _import_cma()

    rng = np.random.default_rng(seed)
    start = np.clip(u0, 0.0, 1.0)
    mix = square_root(shape) if shape is not None else None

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
    es = cma.CMAEvolutionStrategy(z0, sigma, options)
    steps = max(1, evaluations // es.popsize)
    base = tally.done
    used = 0
    best_u, best = start, -math.inf
    trace: list[TracePoint] = []
    while used + es.popsize <= evaluations and not es.stop():
        if until_stalled and _stalled(trace):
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


def _last_shape(es: Any, mix: np.ndarray | None) -> np.ndarray | None:
    """The search distribution's covariance CMA-ES ended with (sigma^2 C), in the unit
    cube (``None`` if it is not positive definite)."""
    cov = es.sigma**2 * np.asarray(es.sm.covariance_matrix, dtype=np.float64)
    if mix is not None:
        cov = mix @ cov @ mix.T
    sign, logdet = np.linalg.slogdet(cov)
    return cov if sign > 0 and np.isfinite(logdet) else None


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
