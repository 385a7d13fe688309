"""Every objective the optimiser can maximise, by the name a config gives it.

One entry an objective: its name (the ``objective:`` setting), what it is called on
the progress bar, in a figure's title and on its axis, and the class that evaluates
it, imported only when a calibration makes one (the kernels compile with numba). A
new objective is its module and one line here.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np

    from floorcal.calib.config import CalibrationSettings
    from floorcal.calib.problem import Problem


class Objective(Protocol):
    """``objective(X) -> values``: one value for every row of X (higher is better)."""

    problem: Problem
    evaluations: int

    def __call__(self, xs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ObjectiveKind:
    """One objective: its names for people, and where its class lives."""

    name: str  # the ``objective:`` setting
    short: str  # on the progress bar
    title: str  # in a figure's title
    axis: str  # on a figure's axis, with its unit
    module: str  # of the class, e.g. floorcal.calib.crispness
    class_name: str  # constructed as Class(problem, threads=...)

    def make(self, problem: Problem, threads: int = 0) -> Objective:
        cls = getattr(importlib.import_module(self.module), self.class_name)
        return cls(problem, threads=threads)


OBJECTIVES: Mapping[str, ObjectiveKind] = {
    kind.name: kind
    for kind in (
        ObjectiveKind("map_information", "I(m)", "Map Information I(m)", "I(m) (bits/cell)",
                      "floorcal.calib.objective", "MapObjective"),
        ObjectiveKind("crispness", "crispness", "crispness", "crispness",
                      "floorcal.calib.crispness", "CrispnessObjective"),
        ObjectiveKind("thinness", "thinness",
                      "thinness (minus the mean squared distance to the lines)", "thinness (cm²)",
                      "floorcal.calib.thinness", "ThinnessObjective"),
    )
}  # fmt: skip


AUTO = "auto"
"""The ``objective:`` that chooses by measurement among :data:`AUTO_OBJECTIVES`."""
AUTO_OBJECTIVES = ("crispness", "thinness")


def other_name(name: str) -> str:
    """The objective a result of ``name`` is checked with too: thinness for crispness (it
    sees the contraction crispness and I(m) reward), else crispness."""
    return "thinness" if name != "thinness" else "crispness"


def objective_for(problem: Problem, settings: CalibrationSettings) -> Objective:
    """The objective ``settings`` optimises (``objective``, on ``threads`` threads), of
    ``problem``'s scans."""
    return OBJECTIVES[settings.objective].make(problem, threads=settings.threads)
