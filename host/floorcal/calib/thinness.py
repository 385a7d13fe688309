"""Thinness: how close the scans' end points lie to the walls' lines, along them free.

Crispness and I(m) both reward a map whose scans pile up on fewer cells. On a
long drive beside long walls that rewards shrinking the odometry: every scan
sees a stretch of wall around the robot, and pulling the robot's positions
together makes those stretches overlap more, though no point moves off its
wall (docs/calibration.md, "Long drives: the contraction bias and thinness"). Thinness
measures only the distance of the points *across* the walls: the end points
are splatted with bilinear weights into a coarse grid (``thin_resolution``,
20 cm) as weighted moments, and every cell contributes the smallest
eigenvalue of its points' scatter matrix, the weighted sum of their squared
distances to the cell's best-fitting line. Sliding a scan along a straight
wall leaves that unchanged, so the objective does not favour a shrunken map.

The value is minus that sum over all points, divided by their number (cm²:
minus the mean squared distance of an end point to its line; higher is
better, as every objective here), summed over the windows of the drive like
the crispness. It is continuous in the parameters (bilinear weights).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from floorcal.calib.geometry import WindowedSplat, end_in_cells, laser_in_cells, scan_poses

if TYPE_CHECKING:
    from floorcal.calib.problem import Problem

MOMENTS = 6  # per cell: weight, sum u, sum v, sum uu, sum uv, sum vv
CM2_PER_M2 = 1e4


@nb.njit(cache=True, inline="always")
def _line_residual(m) -> float:
    """The smallest eigenvalue of the scatter matrix of a cell's moments ``m``: the
    weighted sum of squared distances of its points to their best-fitting line."""
    w = m[0]
    if w <= 0.0:
        return 0.0
    mu = m[1] / w
    mv = m[2] / w
    a = m[3] - w * mu * mu
    b = m[4] - w * mu * mv
    c = m[5] - w * mv * mv
    half = 0.5 * (a - c)
    return max(0.5 * (a + c) - math.sqrt(half * half + b * b), 0.0)


@nb.njit(cache=True)
def _thinness_one(
    wheel, laser, pose, scan_laser, offsets, end_x, end_y, edges,
    moments, touched, width, x_limit, y_limit, x0, y0, inv_h, sums,
) -> None:  # fmt: skip
    """Window sums of one parameter vector into ``sums`` (W, 2): minus the line residual
    of window w's points (cm²) and their number; window w is the scans
    ``edges[w]:edges[w + 2]``. ``moments`` must be zero and is left zero."""
    h = 1.0 / inv_h
    poses = scan_poses(wheel, laser, pose)
    for w in range(edges.shape[0] - 2):
        n_touched = 0
        points = 0
        for s in range(edges[w], edges[w + 2]):
            fx, fy, c, sn = laser_in_cells(poses, laser, scan_laser, s, x0, y0, inv_h)
            for b in range(offsets[s], offsets[s + 1]):
                base, ax, ay = end_in_cells(fx, fy, c, sn, end_x[b], end_y[b], x_limit,
                                            y_limit, width)  # fmt: skip
                if base < 0:
                    continue
                for corner in range(4):
                    dx = corner & 1
                    dy = corner >> 1
                    k = base + dy * width + dx
                    weight = (ax if dx else 1.0 - ax) * (ay if dy else 1.0 - ay)
                    if weight <= 0.0:
                        continue
                    if moments[k, 0] == 0.0:
                        touched[n_touched] = k
                        n_touched += 1
                    # Coordinates from the cell's own corner keep the sums small.
                    u = (ax - dx) * h
                    v = (ay - dy) * h
                    moments[k, 0] += weight
                    moments[k, 1] += weight * u
                    moments[k, 2] += weight * v
                    moments[k, 3] += weight * u * u
                    moments[k, 4] += weight * u * v
                    moments[k, 5] += weight * v * v
                points += 1
        residual = 0.0
        for i in range(n_touched):
            k = touched[i]
            residual += _line_residual(moments[k])
            for d in range(MOMENTS):
                moments[k, d] = 0.0
        sums[w, 0] = -CM2_PER_M2 * residual
        sums[w, 1] = points


@nb.njit(cache=True, parallel=True)
def _thinness_batch(
    wheels, lasers, pose, scan_laser, offsets, end_x, end_y, edges,
    moments, touched, width, x_limit, y_limit, x0, y0, inv_h, sums,
) -> None:  # fmt: skip
    n_threads = moments.shape[0]
    for t in nb.prange(n_threads):
        for m in range(t, wheels.shape[0], n_threads):
            _thinness_one(wheels[m], lasers[m], pose, scan_laser, offsets, end_x, end_y, edges,
                          moments[t], touched[t], width, x_limit, y_limit, x0, y0, inv_h,
                          sums[m])  # fmt: skip


class ThinnessObjective(WindowedSplat):
    """``objective(X) -> thinness`` of every row of X (cm²; higher, nearer 0, is thinner)."""

    def __init__(
        self, problem: Problem, threads: int = 0, resolution: float | None = None
    ) -> None:
        super().__init__(problem, threads, resolution or problem.settings.thin_resolution)
        cells = self._width * self._height
        self._moments = np.zeros((self.threads, cells, MOMENTS))
        # Every point touches at most 4 cells; no window touches more than the grid.
        most = max(1, min(8 * self._most_half_beams, cells))
        self._touched = np.empty((self.threads, most), dtype=np.int64)

    def _fill(self, wheels: np.ndarray, lasers: np.ndarray, sums: np.ndarray) -> None:
        _thinness_batch(wheels, lasers, self.pose_args(), *self.beam_args(), self._moments,
                        self._touched, *self.grid_args(), sums)  # fmt: skip
