"""Where the scans are for a parameter vector: what every objective shares.

:func:`laser_frame` and :func:`beam_end` are the one laser-to-world transform
(compiled, callable from Python too). :class:`ScanGeometry` holds the
parameter-independent index arrays that take the odometry (integrated only up
to the wheel samples the scans need) to the robot pose at every selected scan
stamp, by linear interpolation between the wheel samples around it, and splits
a parameter vector into the wheel and laser rows the compiled kernels take.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from floorcal.robot.integrator import integrate_at

if TYPE_CHECKING:
    from floorcal.calib.problem import Problem

Beams = float | np.ndarray  # one beam, or arrays of them


@nb.njit(cache=True, inline="always")
def laser_frame(
    px: float, py: float, th: float, lx: float, ly: float, lyaw: float
) -> tuple[float, float, float, float]:
    """A laser at (lx, ly, lyaw) on a body at (px, py, th): the laser's origin (ox, oy)
    and the cosine and sine of its heading, in the body's outer frame.

    With the body at (0, 0, 0) this is the laser in the robot frame (eqs 6-7).
    """
    ct = math.cos(th)
    st = math.sin(th)
    return px + ct * lx - st * ly, py + st * lx + ct * ly, math.cos(th + lyaw), math.sin(th + lyaw)


@nb.njit(cache=True, inline="always")
def beam_end(
    ox: float, oy: float, c: float, s: float, r: Beams, cos_a: Beams, sin_a: Beams
) -> tuple[Beams, Beams]:
    """End point of a beam of range ``r`` at bearing (cos_a, sin_a) in a laser frame at
    (ox, oy) with heading (c, s) (from :func:`laser_frame`; scale c, s and the origin
    alike to work in other units, e.g. grid cells)."""
    return ox + r * (c * cos_a - s * sin_a), oy + r * (s * cos_a + c * sin_a)


@nb.njit(cache=True, inline="always")
def laser_in_cells(poses, laser, scan_laser, s, x0, y0, inv_h) -> tuple[float, float, float, float]:
    """Scan ``s``'s laser frame in a splat grid's cell units (cells of 1/``inv_h`` m from
    (x0, y0)): its origin (fx, fy) and its heading's cosine and sine scaled to cells per
    metre, for :func:`end_in_cells`. Once per scan, so a beam costs no trigonometry."""
    j = scan_laser[s]
    ox, oy, c, sn = laser_frame(poses[s, 0], poses[s, 1], poses[s, 2],
                                laser[j, 0], laser[j, 1], laser[j, 2])  # fmt: skip
    return (ox - x0) * inv_h, (oy - y0) * inv_h, c * inv_h, sn * inv_h


@nb.njit(cache=True, inline="always")
def end_in_cells(fx, fy, c, sn, bx, by, x_limit, y_limit, width) -> tuple[int, float, float]:
    """A beam's end point (bx, by) in its laser's frame (m), with that frame in cells from
    :func:`laser_in_cells`: the cell k at the lower left of the point and the point's
    fractions (ax, ay) across it; k = -1 when the point or a neighbour cell is off the
    grid (``width`` cells a row; ``x_limit``, ``y_limit``: its width and height less 1)."""
    gx = fx + c * bx - sn * by
    gy = fy + sn * bx + c * by
    if not (gx >= 0.0 and gx < x_limit and gy >= 0.0 and gy < y_limit):
        return -1, 0.0, 0.0
    ix = int(gx)
    iy = int(gy)
    return iy * width + ix, gx - ix, gy - iy


@nb.njit(cache=True)
def scan_poses(wheel, laser, pose):
    """Robot pose (x, y, th) at every scan, (S, 3), for the wheel rows ``wheel`` (F, 3)
    and laser rows ``laser`` (L, 4): a laser's scans are placed at their stamps plus its
    time offset ``laser[j, 3]``.

    ``pose`` is :meth:`ScanGeometry.pose_args`. Without time offsets the odometry is
    integrated only at the wheel samples around the scans (``wanted``, looked up by
    ``ia``, ``ib``, ``frac``); with them, at every sample, and each scan's interval is
    found at its shifted time (held at the first or last sample outside the wheel data).
    """
    dphi, floor_of_interval, wanted, ia, ib, frac, wheel_t, stamp, scan_laser = pose
    shifted = False
    for j in range(laser.shape[0]):
        if laser[j, 3] != 0.0:
            shifted = True
    poses = np.empty((ia.shape[0], 3))
    if not shifted:
        at = np.empty((wanted.shape[0], 3))
        integrate_at(dphi, floor_of_interval, wheel, wanted, at)
        for s in range(ia.shape[0]):
            f = frac[s]
            for d in range(3):
                poses[s, d] = at[ia[s], d] + f * (at[ib[s], d] - at[ia[s], d])
        return poses
    n = wheel_t.shape[0]
    at = np.empty((n, 3))
    integrate_at(dphi, floor_of_interval, wheel, np.arange(n), at)
    for s in range(ia.shape[0]):
        t = stamp[s] + laser[scan_laser[s], 3]
        i = min(max(np.searchsorted(wheel_t, t, side="right") - 1, 0), n - 2)
        f = min(max((t - wheel_t[i]) / (wheel_t[i + 1] - wheel_t[i]), 0.0), 1.0)
        for d in range(3):
            poses[s, d] = at[i, d] + f * (at[i + 1, d] - at[i, d])
    return poses


class ScanGeometry:
    """Base of the objectives: the problem, thread count and pose look-up arrays."""

    def __init__(self, problem: Problem, threads: int = 0) -> None:
        self.problem = problem
        self.threads = threads or nb.config.NUMBA_NUM_THREADS
        sc = problem.scans
        self._wanted = np.unique(np.concatenate([sc.sample, sc.sample + 1])).astype(np.int64)
        self._ia = np.searchsorted(self._wanted, sc.sample).astype(np.int64)
        self._ib = np.searchsorted(self._wanted, sc.sample + 1).astype(np.int64)
        self._floor = problem.floor_of_interval.astype(np.int64)
        self.evaluations = 0

    def rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The wheel rows (..., F, 3) and laser rows (..., L, 4) of ``x`` (D,) or (n, D):
        (Rl, Rr, l) and (x, y, yaw, time offset)."""
        space = self.problem.space
        return (
            np.ascontiguousarray(space.wheel_params(x), dtype=np.float64),
            np.ascontiguousarray(space.laser_rows(x), dtype=np.float64),
        )

    def pose_args(self) -> tuple:
        """What every compiled kernel takes after the wheel and laser rows to place the
        scans (one tuple: :func:`scan_poses` unpacks it)."""
        p = self.problem
        sc = p.scans
        return (p.dphi, self._floor, self._wanted, self._ia, self._ib, sc.frac,
                p.wheel_stamps, sc.stamp, sc.laser)  # fmt: skip

    def scan_poses(self, x: np.ndarray) -> np.ndarray:
        """Robot pose (x, y, th) at every selected scan, shape (S, 3)."""
        return scan_poses(*self.rows(x), self.pose_args())


class WindowedSplat(ScanGeometry):
    """Base of the objectives that splat the beams' end points into a grid of their own
    (``resolution`` m cells over the occupancy grid's area), window by window of the drive
    (``window_turn``).

    Such an objective is ``sum_w a_w / sum_w n_w`` over the windows w, with n_w the points
    that landed in window w: a subclass's kernel fills the window sums (a_w, n_w) of every
    candidate (:meth:`window_sums`), and the value follows from them
    (:func:`windows_value`). The beams are kept as their end points in their laser's frame
    in float32 (a tenth of a micrometre at 6 m; 8 bytes a beam, where range, cosine and
    sine took 24): an evaluation streams them once per window.
    """

    def __init__(self, problem: Problem, threads: int, resolution: float) -> None:
        super().__init__(problem, threads)
        self.resolution = resolution
        spec = problem.grid
        self._width = int(math.ceil(spec.width * spec.resolution / resolution)) + 2
        self._height = int(math.ceil(spec.height * spec.resolution / resolution)) + 2
        self.edges = problem.window_edges(problem.settings.window_turn)
        sc = problem.scans
        self._end_x = (sc.ranges * sc.cos_a).astype(np.float32)
        self._end_y = (sc.ranges * sc.sin_a).astype(np.float32)
        beams = np.diff(sc.offsets[self.edges])
        self._most_half_beams = int(beams.max()) if beams.size else 0  # of one half window

    @property
    def windows(self) -> int:
        return len(self.edges) - 2

    @property
    def window_start(self) -> np.ndarray:
        """First scan of every window (window w is halves w and w + 1 of ``edges``)."""
        return self.edges[:-2]

    @property
    def window_end(self) -> np.ndarray:
        """End (exclusive) of every window's scans."""
        return self.edges[2:]

    def beam_args(self) -> tuple:
        """The scans' beams and the windows' half edges: what the kernels take after the
        pose."""
        sc = self.problem.scans
        return (sc.laser, sc.offsets, self._end_x, self._end_y, self.edges)

    def grid_args(self) -> tuple:
        """Width (cells), the limits of a point's cell (width and height less 1), origin (m)
        and cells per metre of the splat grid."""
        g = self.problem.grid
        return (self._width, float(self._width - 1), float(self._height - 1), g.x0, g.y0,
                1.0 / self.resolution)  # fmt: skip

    def _fill(self, wheels: np.ndarray, lasers: np.ndarray, sums: np.ndarray) -> None:
        raise NotImplementedError

    def window_sums(self, xs: np.ndarray) -> np.ndarray:
        """(a_w, n_w) of every window for every row of ``xs`` (n, D): shape (n, W, 2)."""
        xs = np.atleast_2d(xs)
        sums = np.zeros((xs.shape[0], self.windows, 2))
        self._fill(*self.rows(xs), sums)
        self.evaluations += xs.shape[0]
        return sums

    def __call__(self, xs: np.ndarray) -> np.ndarray:
        return windows_value(self.window_sums(xs))


def windows_value(sums: np.ndarray) -> np.ndarray:
    """``sum_w a_w / sum_w n_w`` of window sums (..., W, 2); 0 where no point landed."""
    a = sums[..., 0].sum(axis=-1)
    n = sums[..., 1].sum(axis=-1)
    return np.divide(a, n, out=np.zeros_like(a), where=n > 0)
