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

from floorcal.calib.geometry import WindowedSplat, end_in_cells, laser_in_cells, scan_poses

if TYPE_CHECKING:
    from floorcal.calib.problem import Problem


@nb.njit(cache=True, inline="always")
def _splat_half(
    poses, laser, scan_laser, offsets, end_x, end_y, first, stop, grid, slot, cell,
    width, x_limit, y_limit, x0, y0, inv_h,
) -> tuple[int, float]:  # fmt: skip
    """Splat the end points of scans ``first:stop`` into the grid's ``slot`` with bilinear
    weights, each point's cell into ``cell``; the number of points on the grid and the sum
    of their weights times the density in the other slot (the half before).

    ``grid`` holds two slots a cell, side by side (cell k's slot at 2 k + slot). Indices
    are unsigned: numba would otherwise test each for Python's negative wrap-around."""
    own = nb.uint64(slot)
    other = nb.uint64(1 - slot)
    right = nb.uint64(2)
    row = nb.uint64(2 * width)
    count = 0
    shared = 0.0
    for s in range(first, stop):
        fx, fy, c, sn = laser_in_cells(poses, laser, scan_laser, s, x0, y0, inv_h)
        for b in range(offsets[s], offsets[s + 1]):
            k, ax, ay = end_in_cells(fx, fy, c, sn, end_x[b], end_y[b], x_limit, y_limit,
                                     width)  # fmt: skip
            if k < 0:
                continue
            w00 = (1.0 - ax) * (1.0 - ay)
            w10 = ax * (1.0 - ay)
            w01 = (1.0 - ax) * ay
            w11 = ax * ay
            lo = nb.uint64(2 * k)  # cell k's first slot; its right neighbour 2 on
            hi = lo + row  # the cell above
            shared += (w00 * grid[lo + other] + w10 * grid[lo + right + other]
                       + w01 * grid[hi + other] + w11 * grid[hi + right + other])  # fmt: skip
            grid[lo + own] += w00
            grid[lo + right + own] += w10
            grid[hi + own] += w01
            grid[hi + right + own] += w11
            cell[count] = k
            count += 1
    return count, shared


@nb.njit(cache=True, inline="always")
def _take_off(grid, slot, cell, count, width) -> float:
    """Zero the cells of ``slot`` that the ``count`` points of ``cell`` were splatted on;
    the sum of their densities squared (a cell counted once: it is zero the next time)."""
    own = nb.uint64(slot)
    right = nb.uint64(2)
    row = nb.uint64(2 * width)
    acc = 0.0
    for i in range(count):
        lo = nb.uint64(2 * cell[i]) + own
        hi = lo + row
        for j in (lo, lo + right, hi, hi + right):
            g = grid[j]
            acc += g * g
            grid[j] = 0.0
    return acc


@nb.njit(cache=True)
def _crispness_one(
    wheel, laser, pose, scan_laser, offsets, end_x, end_y, edges, grid, cell,
    width, x_limit, y_limit, x0, y0, inv_h, sums,
) -> None:  # fmt: skip
    """Window sums of one parameter vector (its wheel and laser rows) into ``sums`` (W, 2):
    the self-density of window w's points and their number. ``grid`` (cells, 2) must be
    zero and is left zero; ``cell`` (2, most points of a half) is scratch.

    The self-density of a set of points is the sum over cells of its density squared
    (sum_i sum_j K(p_i, p_j)). Window w is halves w and w + 1 (``edges``), so its value
    is the halves' own plus twice the one between them. The halves alternate between
    the grid's two slots: each half is splatted into its slot while it reads the half
    before in the other (their shared density), and that half before is then taken off,
    its own density summed on the way. Two passes over every point, where a window at a
    time took six (each point lies in two windows).
    """
    poses = scan_poses(wheel, laser, pose)
    halves = edges.shape[0] - 1
    own = np.zeros(halves)
    shared = np.zeros(halves)  # with the half before
    points = np.zeros(halves, dtype=np.int64)
    for h in range(halves):
        now = h & 1
        points[h], shared[h] = _splat_half(poses, laser, scan_laser, offsets, end_x, end_y,
                                           edges[h], edges[h + 1], grid, now, cell[now], width,
                                           x_limit, y_limit, x0, y0, inv_h)  # fmt: skip
        if h > 0:
            own[h - 1] = _take_off(grid, 1 - now, cell[1 - now], points[h - 1], width)
    last = halves - 1
    own[last] = _take_off(grid, last & 1, cell[last & 1], points[last], width)
    for w in range(halves - 1):
        sums[w, 0] = own[w] + 2.0 * shared[w + 1] + own[w + 1]
        sums[w, 1] = points[w] + points[w + 1]


@nb.njit(cache=True, parallel=True)
def _crispness_batch(
    wheels, lasers, pose, scan_laser, offsets, end_x, end_y, edges, grids, cells,
    width, x_limit, y_limit, x0, y0, inv_h, sums,
) -> None:  # fmt: skip
    n_threads = grids.shape[0]
    for t in nb.prange(n_threads):
        for m in range(t, wheels.shape[0], n_threads):
            _crispness_one(wheels[m], lasers[m], pose, scan_laser, offsets, end_x, end_y, edges,
                           grids[t], cells[t], width, x_limit, y_limit, x0, y0, inv_h,
                           sums[m])  # fmt: skip


class CrispnessObjective(WindowedSplat):
    """``objective(X) -> crispness`` of every row of X (higher is crisper)."""

    def __init__(
        self, problem: Problem, threads: int = 0, resolution: float | None = None
    ) -> None:
        super().__init__(problem, threads, resolution or problem.settings.crisp_resolution)
        # Two slots a cell, side by side: a point reads one and adds to the other in one
        # cache line.
        self._grids = np.zeros((self.threads, 2 * self._width * self._height), dtype=np.float32)
        self._cells = np.empty((self.threads, 2, self._most_half_beams), dtype=np.int32)

    def _fill(self, wheels: np.ndarray, lasers: np.ndarray, sums: np.ndarray) -> None:
        _crispness_batch(wheels, lasers, self.pose_args(), *self.beam_args(), self._grids,
                         self._cells, *self.grid_args(), sums)  # fmt: skip
