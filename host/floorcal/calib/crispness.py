"""Point-cloud crispness: how sharply the scans' end points pile up on the walls.

With the right parameters every scan sees a wall at the same place, so the
cloud of beam end points is as concentrated as it can be. The measure here is
the quadratic (Renyi) form ``sum_c rho_c^2 / n``: the end points are splatted
into a fine grid with bilinear weights (``rho_c`` = weight landing in cell c)
and the squared weights summed. It equals ``sum_ij K(p_i, p_j) / n`` for a
tent kernel one cell wide, so it is continuous in the parameters (unlike a
count of distinct hit cells) and costs O(beams), with no ray traversal.

This is the default calibration objective: on simulated sessions with
URG-like range noise the paper's I(m) peaks about 1 % away from the true
translation scale while crispness peaks at it (docs/calibration.md). Each
candidate of a batch is evaluated on its own thread with its own grid.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from floorcal.calib.geometry import WindowedSplat, scan_end_in_cells, scan_poses

if TYPE_CHECKING:
    from floorcal.calib.problem import Problem


@nb.njit(cache=True)
def _crispness_one(
    wheel, laser, pose,
    scan_laser, offsets, ranges, cos_a, sin_a, window_start, window_end,
    grid, cell, wx, wy, width, height, x0, y0, inv_h,
) -> float:  # fmt: skip
    """Crispness of one parameter vector (its wheel and laser rows), summed over the
    windows of scans ``window_start[w]:window_end[w]``; ``grid`` must be zero and is
    left zero."""
    poses = scan_poses(wheel, laser, pose)
    acc = 0.0
    total = 0
    for w in range(window_start.shape[0]):
        count = _splat_window(poses, laser, scan_laser, offsets, ranges, cos_a, sin_a,
                              window_start[w], window_end[w], grid, cell, wx, wy, width,
                              height, x0, y0, inv_h)  # fmt: skip
        acc += _self_density(grid, cell, wx, wy, count, width)
        total += count
    return acc / total if total else 0.0


@nb.njit(cache=True, inline="always")
def _splat_window(
    poses, laser, scan_laser, offsets, ranges, cos_a, sin_a, first, stop,
    grid, cell, wx, wy, width, height, x0, y0, inv_h,
) -> int:  # fmt: skip
    """Splat the end points of scans ``first:stop``, remembering each point's cell and
    weights; the number of points that landed."""
    count = 0
    for s in range(first, stop):
        for b in range(offsets[s], offsets[s + 1]):
            k, ax, ay = scan_end_in_cells(poses, laser, scan_laser, s, b, ranges, cos_a, sin_a,
                                          width, height, x0, y0, inv_h)  # fmt: skip
            if k < 0:
                continue
            grid[k] += (1.0 - ax) * (1.0 - ay)
            grid[k + 1] += ax * (1.0 - ay)
            grid[k + width] += (1.0 - ax) * ay
            grid[k + width + 1] += ax * ay
            cell[count] = k
            wx[count] = ax
            wy[count] = ay
            count += 1
    return count


@nb.njit(cache=True, inline="always")
def _self_density(grid, cell, wx, wy, count, width) -> float:
    """Sum over the ``count`` splatted points of their weights times the density they
    landed on; clears the grid."""
    acc = 0.0
    for i in range(count):
        k = cell[i]
        ax = wx[i]
        ay = wy[i]
        acc += (1.0 - ay) * ((1.0 - ax) * grid[k] + ax * grid[k + 1]) + ay * (
            (1.0 - ax) * grid[k + width] + ax * grid[k + width + 1]
        )
    for i in range(count):
        k = cell[i]
        grid[k] = 0.0
        grid[k + 1] = 0.0
        grid[k + width] = 0.0
        grid[k + width + 1] = 0.0
    return acc


@nb.njit(cache=True, parallel=True)
def _crispness_batch(
    wheels, lasers, pose,
    scan_laser, offsets, ranges, cos_a, sin_a, window_start, window_end,
    grids, cells, wxs, wys, width, height, x0, y0, inv_h, out,
) -> None:  # fmt: skip
    n_threads = grids.shape[0]
    for t in nb.prange(n_threads):
        for m in range(t, wheels.shape[0], n_threads):
            out[m] = _crispness_one(
                wheels[m], lasers[m], pose,
                scan_laser, offsets, ranges, cos_a, sin_a, window_start, window_end,
                grids[t], cells[t], wxs[t], wys[t], width, height, x0, y0, inv_h,
            )  # fmt: skip


class CrispnessObjective(WindowedSplat):
    """``objective(X) -> crispness`` of every row of X (higher is crisper)."""

    def __init__(
        self, problem: Problem, threads: int = 0, resolution: float | None = None
    ) -> None:
        super().__init__(problem, threads, resolution or problem.settings.crisp_resolution)
        self._grids = np.zeros((self.threads, self._width * self._height), dtype=np.float32)
        n = problem.scans.ranges.size
        self._cells = np.empty((self.threads, n), dtype=np.int64)
        self._wx = np.empty((self.threads, n), dtype=np.float32)
        self._wy = np.empty((self.threads, n), dtype=np.float32)

    def __call__(self, xs: np.ndarray) -> np.ndarray:
        xs = np.atleast_2d(xs)
        out = np.empty(xs.shape[0])
        _crispness_batch(*self.rows(xs), self.pose_args(), *self.beam_args(), self._grids,
                         self._cells, self._wx, self._wy, *self.grid_args(), out)  # fmt: skip
        self.evaluations += xs.shape[0]
        return out
