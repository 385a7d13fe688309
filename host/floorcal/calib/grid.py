"""Occupancy grid and Map Information (the paper's eqs 1-2), compiled with numba.

A map is one int64 per cell packing two counts: free updates in the low 32
bits, occupied updates in the high 32 bits; the cell's base-2 log-odds is
``n_occ * L_OCC + n_free * L_FREE``, so building a map is integer adds only.

Beams are traversed exactly: every cell that the segment from the beam origin
to its end point crosses gets one free update, the end cell one occupied
update instead. The walk steps along the beam's major axis one column (or
row) at a time and, within the column, updates the cell it enters and the one
it leaves (the same cell adds 0): no data-dependent branch per cell, which is
what makes this several times faster than a classic Amanatides-Woo loop. The
minor coordinate is carried in 32.32 fixed point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

L_OCC = 1.2224  # log2(0.7 / 0.3)
L_FREE = -0.585  # log2(0.4 / 0.6)

FREE_ONE = np.int64(1)
OCC_ONE = np.int64(1) << np.int64(32)
_LOW32 = np.int64(0xFFFFFFFF)
_FIXED_ONE = float(1 << 32)


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a grid: lower-left corner (m), cell size (m), cells along x and y."""

    x0: float
    y0: float
    resolution: float
    width: int
    height: int

    @classmethod
    def around(cls, xs: np.ndarray, ys: np.ndarray, margin: float, resolution: float) -> GridSpec:
        """The smallest grid holding the points (xs, ys) plus ``margin`` on every side.

        Cell borders lie on multiples of ``resolution`` from the frame's origin, so
        maps of one log built for different parameter bounds share their cells
        (and their I(m), which depends on where the cell borders fall).
        """
        x0 = math.floor((float(np.min(xs)) - margin) / resolution) * resolution
        y0 = math.floor((float(np.min(ys)) - margin) / resolution) * resolution
        width = int(math.ceil((float(np.max(xs)) + margin - x0) / resolution)) + 1
        height = int(math.ceil((float(np.max(ys)) + margin - y0) / resolution)) + 1
        return cls(x0, y0, resolution, width, height)

    @property
    def cells(self) -> int:
        return self.width * self.height

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def new_map(self) -> np.ndarray:
        return np.zeros(self.cells, dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _walk(grid, ax, ay, bx, by, major_stride, minor_stride) -> None:
    """Free update of every cell from (ax, ay) to (bx, by), ax <= bx, grid coordinates.

    Coordinates are cell units along the major (a->b) and minor axes; a cell's
    index is ``major * major_stride + minor * minor_stride``. Indices are
    unsigned: numba would otherwise test every signed index for Python's
    negative wrap-around, a quarter of the walk's time. None is negative: both
    ends lie inside the grid and the fixed-point minor coordinate, truncated
    towards zero, stays between them.
    """
    major = nb.uint64(major_stride)
    minor = nb.uint64(minor_stride)
    c0 = int(ax)
    c1 = int(bx)
    r = nb.uint64(int(ay))
    if c1 == c0:
        base = nb.uint64(c0) * major
        re = nb.uint64(int(by))
        grid[base + r * minor] += FREE_ONE
        grid[base + re * minor] += FREE_ONE if re != r else 0
        return
    slope = (by - ay) / (bx - ax)
    y_fixed = np.int64((ay + (c0 + 1 - ax) * slope) * _FIXED_ONE)
    slope_fixed = np.int64(slope * _FIXED_ONE)
    base = nb.uint64(c0) * major
    re = nb.uint64(y_fixed >> 32)
    grid[base + r * minor] += FREE_ONE
    grid[base + re * minor] += FREE_ONE if re != r else 0
    r = re
    for _ in range(c0 + 1, c1):
        base += major
        y_fixed += slope_fixed
        re = nb.uint64(y_fixed >> 32)
        grid[base + r * minor] += FREE_ONE
        grid[base + re * minor] += FREE_ONE if re != r else 0
        r = re
    base += major
    re = nb.uint64(int(by))
    grid[base + r * minor] += FREE_ONE
    grid[base + re * minor] += FREE_ONE if re != r else 0


@nb.njit(cache=True, inline="always")
def trace_beam(grid, width, height, fx, fy, gx, gy, hit) -> None:
    """Add one beam from (fx, fy) to (gx, gy), in grid cell units, to ``grid``.

    The origin must lie inside the grid; an end point outside is moved back
    along the beam to the border and counts as no return. A beam without a
    return (``hit`` False) frees every cell up to and including its end cell.
    """
    # Clip the end point to [0, width) x [0, height) (the origin is inside).
    t = 1.0
    dx = gx - fx
    dy = gy - fy
    hi_x = width - 1e-6
    hi_y = height - 1e-6
    if gx < 0.0:
        t = min(t, -fx / dx)
    elif gx > hi_x:
        t = min(t, (hi_x - fx) / dx)
    if gy < 0.0:
        t = min(t, -fy / dy)
    elif gy > hi_y:
        t = min(t, (hi_y - fy) / dy)
    if t < 1.0:
        gx = min(max(fx + t * dx, 0.0), hi_x)
        gy = min(max(fy + t * dy, 0.0), hi_y)
        dx = gx - fx
        dy = gy - fy
        hit = False
    if abs(dx) >= abs(dy):
        if dx < 0:
            _walk(grid, gx, gy, fx, fy, 1, width)
        else:
            _walk(grid, fx, fy, gx, gy, 1, width)
    else:
        if dy < 0:
            _walk(grid, gy, gx, fy, fx, width, 1)
        else:
            _walk(grid, fy, fx, gy, gx, width, 1)
    if hit:
        grid[nb.uint64(int(gy)) * nb.uint64(width) + nb.uint64(int(gx))] += OCC_ONE - FREE_ONE


@nb.njit(cache=True)
def cell_information(n_free, n_occ) -> float:
    """1 - H(p) of one cell, with p = 1 - 1 / (1 + 2^L), written to stay finite for large |L|."""
    lo = n_occ * L_OCC + n_free * L_FREE
    if lo >= 0.0:
        q = 1.0 / (1.0 + 2.0**lo)
        p = 1.0 - q
    else:
        p = 1.0 / (1.0 + 2.0 ** (-lo))
        q = 1.0 - p
    h = 0.0
    if p > 0.0:
        h -= p * math.log2(p)
    if q > 0.0:
        h -= q * math.log2(q)
    return 1.0 - h


# 1 - H for the small counts that nearly all cells have, so that I(m) costs a
# table look-up per cell instead of exp2 and two log2.
LUT_OCC = 32
LUT_FREE = 256


@nb.njit(cache=True)
def _information_table():
    table = np.empty((LUT_OCC, LUT_FREE))
    for o in range(LUT_OCC):
        for f in range(LUT_FREE):
            table[o, f] = cell_information(f, o)
    return table


INFORMATION_TABLE = _information_table()


@nb.njit(cache=True, inline="always")
def packed_information(g, table) -> float:
    """1 - H of a cell from its packed counts."""
    n_free = g & _LOW32
    n_occ = g >> 32
    if n_occ < LUT_OCC and n_free < LUT_FREE:
        return table[n_occ, n_free]
    return cell_information(n_free, n_occ)


@nb.njit(cache=True)
def map_information_packed(grid, table) -> float:
    """I(m) of eq. 2: mean of (1 - H) over the cells observed at least once."""
    total = 0.0
    observed = 0
    for c in range(grid.shape[0]):
        g = grid[c]
        if g != 0:
            observed += 1
            total += packed_information(g, table)
    return total / observed if observed else 0.0


@nb.njit(cache=True)
def _trace_all(grid, width, height, x0, y0, inv_res, origins, ends, hits) -> None:
    for k in range(origins.shape[0]):
        trace_beam(
            grid, width, height,
            (origins[k, 0] - x0) * inv_res, (origins[k, 1] - y0) * inv_res,
            (ends[k, 0] - x0) * inv_res, (ends[k, 1] - y0) * inv_res,
            hits[k],
        )  # fmt: skip


def build_map(
    spec: GridSpec, origins: np.ndarray, ends: np.ndarray, hits: np.ndarray
) -> np.ndarray:
    """Packed counts for beams ``origins -> ends`` (metres, world frame), shape (cells,).

    For pictures, tests and one-off maps; the calibration's hot path calls
    :func:`trace_beam` from its own compiled loop. Origins must lie in the grid.
    """
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 2)
    inside = (
        (origins[:, 0] >= spec.x0)
        & (origins[:, 1] >= spec.y0)
        & (origins[:, 0] < spec.x0 + spec.width * spec.resolution)
        & (origins[:, 1] < spec.y0 + spec.height * spec.resolution)
    )
    if not inside.all():
        raise ValueError("beam origins outside the grid")
    grid = spec.new_map()
    _trace_all(
        grid, spec.width, spec.height, spec.x0, spec.y0, 1.0 / spec.resolution,
        origins, np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(hits, dtype=np.bool_),
    )  # fmt: skip
    return grid


def unpack(grid: np.ndarray, spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """(n_free, n_occ) as (height, width) int64 arrays."""
    return (grid & _LOW32).reshape(spec.shape), (grid >> 32).reshape(spec.shape)


def probability(n_free: np.ndarray, n_occ: np.ndarray) -> np.ndarray:
    """Occupancy probability per cell, 0.5 where never observed."""
    return 1.0 - 1.0 / (1.0 + np.exp2(n_occ * L_OCC + n_free * L_FREE))


def map_information(n_free: np.ndarray, n_occ: np.ndarray) -> float:
    """I(m) of eq. 2 from count arrays: the plain numpy statement of the formula."""
    observed = (n_free + n_occ) > 0
    if not observed.any():
        return 0.0
    p = probability(n_free[observed], n_occ[observed])
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.where(p > 0, p * np.log2(p), 0.0) - np.where(p < 1, (1 - p) * np.log2(1 - p), 0.0)
    return float(np.sum(1.0 - h) / observed.sum())
