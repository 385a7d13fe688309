"""A calibration problem: the log's data arranged for fast evaluation, and its parameters.

Built once from a session, a robot config and the settings; everything that
does not depend on the parameters (wheel increments, floor of every interval,
selected scans, their beams in the laser frame, segments, grid size) is
computed here, so that an evaluation only integrates odometry and traces beams.
:meth:`Problem.subset` gives the same log with another scan selection (the
stages of a calibration use different ones) without reading the session again:
each scan is filtered once, and warnings are issued once, when it is built.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from floorcal.calib.config import CalibrationSettings, ConfigError, RobotConfig
from floorcal.calib.geometry import beam_end, laser_frame
from floorcal.calib.grid import GridSpec
from floorcal.calib.params import ParameterLayout
from floorcal.calib.scans import median_filter, scan_period, segment_ids
from floorcal.errors import FloorcalError
from floorcal.log.session import FLOORLESS_REGION, LaserScans, Session, SessionError
from floorcal.robot.calibration import LASER_KEYS, WHEEL_KEYS
from floorcal.robot.integrator import body_increments, integrate
from floorcal.robot.kinematics import interval_floors

if TYPE_CHECKING:
    from floorcal.calib.time_offsets import OffsetScan

DEFAULT_FLOOR = FLOORLESS_REGION  # a log without /floor/class is one region (docs/method.md)
MIN_SCANS = 5  # fewer scan times than this cannot constrain 3 + 3 parameters
GRID_MARGIN = 1.0  # m around the nominal map, room for other parameters' maps


class ProblemError(FloorcalError):
    """A log and config that cannot make a calibration problem."""


AT_BOUND_FRACTION = 0.01
"""A result this close to a bound (as a fraction of the search range) is reported: the
optimum may lie outside the bounds, or the log may not determine the parameter."""


class CalibrationWarning(UserWarning):
    """Something the user should know that does not stop the calibration."""


@dataclass(frozen=True)
class ParameterSpace(ParameterLayout):
    """The parameter vector's layout with the search bounds of every parameter."""

    lower: np.ndarray
    upper: np.ndarray
    nominal: np.ndarray | None = None  # the config's nominal parameters (None: the midpoint)

    @property
    def midpoint(self) -> np.ndarray:
        return 0.5 * (self.lower + self.upper)

    @property
    def nominal_point(self) -> np.ndarray:
        """The nominal parameters a result is compared with."""
        return self.midpoint if self.nominal is None else self.nominal

    @property
    def width(self) -> np.ndarray:
        return self.upper - self.lower

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Parameters of the point ``u`` (..., D) of the unit cube spanned by the bounds."""
        return self.lower + u * (self.upper - self.lower)

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """The point of the unit cube for ``x``; a fixed parameter (min = max) is at 0.5."""
        width = self.upper - self.lower
        fixed = width == 0
        return np.where(fixed, 0.5, (x - self.lower) / np.where(fixed, 1.0, width))

    @property
    def fixed(self) -> np.ndarray:
        """(D,) bool: the parameters the config fixes (bounds min = max), never searched."""
        return self.upper == self.lower

    @property
    def fixed_names(self) -> list[str]:
        """FLOOR.KEY / LASER.KEY names of the fixed parameters, in the vector's order."""
        return [name for name, fixed in zip(self.names, self.fixed, strict=True) if fixed]

    @property
    def free(self) -> FreeSpace:
        """The space the stages search: the unit cube of the parameters that are not fixed."""
        return FreeSpace(self)

    def at_bound(
        self, x: np.ndarray, fraction: float = AT_BOUND_FRACTION
    ) -> list[tuple[str, float, str, float]]:
        """The parameters of ``x`` within ``fraction`` of their search range of a bound:
        (name as FLOOR.KEY or LASER.KEY, its value, "lower" or "upper", the bound)."""
        margin = fraction * (self.upper - self.lower)
        found = []
        for name, value, lo, hi, m in zip(
            self.names, x, self.lower, self.upper, margin, strict=True
        ):
            if lo == hi:  # fixed by the config: not a result at a bound
                continue
            if value - lo <= m:
                found.append((name, float(value), "lower", float(lo)))
            elif hi - value <= m:
                found.append((name, float(value), "upper", float(hi)))
        return found


class FreeSpace:
    """The unit cube of a :class:`ParameterSpace`'s free parameters (bounds min < max),
    which the stages search: a point ``u`` (..., K) of it is the parameter vector (..., D)
    with every free parameter scaled by its bounds and every fixed one (min = max) at its
    value, so that the objective still gets whole vectors. Without fixed parameters it is
    the space's own unit cube, to the last bit."""

    def __init__(self, space: ParameterSpace) -> None:
        self.space = space
        self.index = np.flatnonzero(~space.fixed)  # the free parameters' places in the vector
        self._lower = space.lower[self.index]
        self._width = space.upper[self.index] - self._lower

    @property
    def size(self) -> int:
        return len(self.index)

    @property
    def names(self) -> list[str]:
        return [self.space.names[i] for i in self.index]

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """The parameter vectors (..., D) of the points ``u`` (..., K)."""
        u = np.asarray(u, dtype=np.float64)
        x = np.broadcast_to(self.space.lower, (*u.shape[:-1], self.space.size)).copy()
        x[..., self.index] = self._lower + u * self._width
        return x

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """The points (..., K) of the parameter vectors ``x`` (..., D)."""
        return (np.asarray(x)[..., self.index] - self._lower) / self._width


SearchSpace = ParameterSpace | FreeSpace
"""What a stage searches the unit cube of: a calibration's :class:`FreeSpace` (a stage run
on its own may take the whole :class:`ParameterSpace`)."""


@dataclass
class ScanSet:
    """Selected scans of all lasers as flat arrays (parameter-independent)."""

    laser: np.ndarray  # (S,) int, index into ParameterSpace.lasers
    stamp: np.ndarray  # (S,) float64, s
    sample: np.ndarray  # (S,) int, wheel sample at or before the stamp
    frac: np.ndarray  # (S,) float, position between sample and sample + 1
    offsets: np.ndarray  # (S + 1,) int, beams of scan s: offsets[s]:offsets[s+1]
    ranges: np.ndarray  # (n,) float64, filtered, valid beams only
    cos_a: np.ndarray  # (n,) cos of the beam bearing in the laser frame
    sin_a: np.ndarray  # (n,)
    segment: np.ndarray  # (n,) int, segment id within its scan
    group: np.ndarray  # (S,) int, virtual-scan group (scans merged into one virtual scan)

    def __len__(self) -> int:
        return len(self.laser)

    def take(self, keep: np.ndarray) -> ScanSet:
        """The scans where the boolean mask ``keep`` (S,) is true, in the same order."""
        keep = np.asarray(keep, dtype=bool)
        lengths = np.diff(self.offsets)[keep]
        beams = np.repeat(keep, np.diff(self.offsets))
        # Group ids stay dense (the objectives count scans per group with bincount).
        _, group = np.unique(self.group[keep], return_inverse=True)
        return ScanSet(
            laser=self.laser[keep],
            stamp=self.stamp[keep],
            sample=self.sample[keep],
            frac=self.frac[keep],
            offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            ranges=self.ranges[beams],
            cos_a=self.cos_a[beams],
            sin_a=self.sin_a[beams],
            segment=self.segment[beams],
            group=group.astype(np.int64),
        )


@dataclass
class _LaserRows:
    """One laser's scans inside the wheel data's time span, each median-filtered and
    segmented the first time a selection uses it."""

    name: str
    scans: LaserScans
    inside: np.ndarray  # indices of the scans inside the span
    valid: np.ndarray  # (M, B) bool
    median_window: int
    segment_jump: float
    _done: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)

    @classmethod
    def of(
        cls, name: str, scans: LaserScans, wheel_t: np.ndarray, settings: CalibrationSettings,
        msgs: list[str],
    ) -> _LaserRows:  # fmt: skip
        inside = (scans.stamps >= wheel_t[0]) & (scans.stamps <= wheel_t[-1])
        if not inside.all():
            _warn(msgs, f"{name}: {int((~inside).sum())} scans outside the wheel data's time span")
        return cls(name, scans, np.flatnonzero(inside), scans.valid(), settings.median_window,
                   settings.segment_jump)  # fmt: skip

    def filtered(self, picked: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Filtered ranges (NaN = no return) and segment ids of the scans ``picked``."""
        todo = [int(k) for k in picked if int(k) not in self._done]
        if todo:
            ranges = median_filter(self.scans.ranges[todo], self.valid[todo], self.median_window)
            segments = segment_ids(ranges, self.segment_jump)
            for row, k in enumerate(todo):
                self._done[k] = (ranges[row], segments[row])
        done = [self._done[int(k)] for k in picked]
        return [d[0] for d in done], [d[1] for d in done]


@dataclass
class Problem:
    space: ParameterSpace
    settings: CalibrationSettings
    wheel_stamps: np.ndarray  # (N + 1,)
    dphi: np.ndarray  # (N, 2)
    floor_of_interval: np.ndarray  # (N,) int64
    scans: ScanSet
    grid: GridSpec
    warnings: list[str]  # shared by the problem and its subsets
    source: str  # the log, in messages
    laser_rows: tuple[_LaserRows, ...] = field(repr=False)
    # What the look for each laser's time offset before the search found (the bounds of
    # a found one are in the space); empty when it did not run.
    time_offset_scans: tuple[OffsetScan, ...] = ()

    def warn(self, text: str) -> None:
        """Note ``text`` in :attr:`warnings` and issue it as a :class:`CalibrationWarning`."""
        _warn(self.warnings, text)

    def subset(
        self,
        scan_step: int | None = None,
        scan_offset: int | None = None,
        beam_step: int | None = None,
        projection: str | None = None,
    ) -> Problem:
        """The same log and parameters with another scan selection (every ``scan_step``-th
        scan of each laser from ``scan_offset``, every ``beam_step``-th beam; the others
        as in :attr:`settings`), with its own grid; ``self`` if the selection is the same.
        ``projection`` changes only how a map is built from the same scans."""
        given = {"scan_step": scan_step, "scan_offset": scan_offset, "beam_step": beam_step}
        settings = replace(self.settings, **{k: v for k, v in given.items() if v is not None})
        if projection is not None:
            settings = replace(settings, projection=projection)
        if replace(settings, projection=self.settings.projection) == self.settings:
            return self if settings == self.settings else replace(self, settings=settings)
        scans = _select_scans(self.laser_rows, self.wheel_stamps, settings, self.source)
        grid = _grid_for(self.space, settings, self.dphi, self.floor_of_interval, scans,
                         self.wheel_stamps)
        return replace(self, settings=settings, scans=scans, grid=grid)

    def refinement(self) -> Problem:
        """The refinement stage's problem: every ``refine_scan_step``-th scan, or more
        often (down to every ``refine_min_scan_step``-th) for at least ``refine_scans``
        scans of every laser, or less often for at most ``refine_max_scans`` of any."""
        s = self.settings
        return self.subset(scan_step=scan_step_for(self.laser_rows, s.refine_scan_step,
                                                   s.refine_scans, s.refine_max_scans,
                                                   s.refine_min_scan_step))

    def time_blocks(self, blocks: int) -> list[np.ndarray]:
        """Masks (S,) of ``blocks`` consecutive stretches of the drive with equal numbers
        of scans, in time order."""
        order = np.argsort(self.scans.stamp, kind="stable")
        masks = []
        for part in np.array_split(order, blocks):
            mask = np.zeros(len(self.scans), dtype=bool)
            mask[part] = True
            masks.append(mask)
        return masks

    def turning_at_scans(self) -> np.ndarray:
        """Heading change (rad, nominal parameters, either direction counted) up to every
        selected scan, (S,)."""
        nominal = self.space.wheel_params(self.space.midpoint)
        _, dth = body_increments(self.dphi, self.floor_of_interval, nominal)
        turned = np.concatenate([[0.0], np.cumsum(np.abs(dth))])
        sc = self.scans
        return turned[sc.sample] + sc.frac * (turned[sc.sample + 1] - turned[sc.sample])

    def window_edges(self, turn: float) -> np.ndarray:
        """Edges of the halves of the windows of the drive for a windowed objective: window
        w is the scans ``edges[w]:edges[w + 2]`` (scans are in time order), holding
        ``turn`` radians of turning, the next starting ``turn / 2`` later, so every stretch
        of the drive lies in two windows; one window of every scan (edges 0, n, n) when
        ``turn`` is 0 or the drive turns less. The last window runs to the end.

        Turning, not distance, sizes them: a window must turn for the wheel separation
        to show in it, and the heading error that wheel slip adds grows with the turns.
        """
        n = len(self.scans)
        at = self.turning_at_scans()
        if turn <= 0 or at[-1] - at[0] <= turn:
            return np.array([0, n, n], dtype=np.int64)
        starts = np.arange(at[0], at[-1] - 0.5 * turn, 0.5 * turn)  # two or more
        first = np.searchsorted(at, starts, side="left")
        last = np.searchsorted(at, starts[-2] + turn, side="left")
        return np.concatenate([first, [last, n]]).astype(np.int64)

    def windows(self, turn: float) -> tuple[np.ndarray, np.ndarray]:
        """The windows of :meth:`window_edges` as scan ranges ``start[w]:end[w]``."""
        edges = self.window_edges(turn)
        return edges[:-2], edges[2:]

    def leave_out(self, mask: np.ndarray) -> Problem:
        """The same problem without the scans where ``mask`` is true (same grid)."""
        return replace(self, scans=self.scans.take(~np.asarray(mask, dtype=bool)))


def _warn(messages: list[str], text: str) -> None:
    messages.append(text)
    warnings.warn(text, CalibrationWarning, stacklevel=3)


def session_wheel_increments(session: Session) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Session.wheel_increments`, its error a :class:`ProblemError`."""
    try:
        return session.wheel_increments()
    except SessionError as err:
        raise ProblemError(str(err)) from None


def merge_short_runs(
    stamps: np.ndarray, labels: np.ndarray, min_run_s: float, msgs: list[str]
) -> np.ndarray:
    """Labels with every run shorter than ``min_run_s`` given its preceding run's label.

    A classifier's occasional wrong decision would otherwise open a floor
    region of a second or two whose parameters nothing constrains. A run
    lasts from its first decision to the next run's first (the last run, to
    the last decision). The first run, if short, takes the following label.
    """
    labels = labels.astype(str).copy()
    if min_run_s <= 0 or len(labels) < 2:
        return labels
    merged = 0
    while True:
        starts = np.flatnonzero(np.concatenate([[True], labels[1:] != labels[:-1]]))
        if len(starts) < 2:
            break
        ends = np.append(stamps[starts[1:]], stamps[-1])
        short = np.flatnonzero(ends - stamps[starts] < min_run_s)
        if len(short) == 0:
            break
        k = short[0]  # one at a time: merging can join its neighbours into one run
        stop = starts[k + 1] if k + 1 < len(starts) else len(labels)
        labels[starts[k] : stop] = labels[starts[k] - 1] if k > 0 else labels[stop]
        merged += 1
    if merged:
        _warn(msgs, f"{merged} /floor/class run(s) shorter than {min_run_s:g} s merged into "
                    "the floor before them")  # fmt: skip
    return labels


def _floors(
    session: Session, config: RobotConfig, stamps: np.ndarray, min_run_s: float, msgs: list[str]
):
    fc = session.floor_class
    if fc is None or len(fc) == 0:
        labels = [DEFAULT_FLOOR]
        if config.floors and DEFAULT_FLOOR not in config.floors:
            only = list(config.floors)
            _warn(msgs, f"the log has no /floor/class: one region {DEFAULT_FLOOR!r} "
                        f"(config floors {only} unused)")  # fmt: skip
        return labels, np.zeros(len(stamps) - 1, dtype=np.int64)
    order = np.argsort(fc.stamps, kind="stable")
    class_t = fc.stamps[order]
    class_label = merge_short_runs(class_t, fc.labels[order], min_run_s, msgs)
    labels = list(dict.fromkeys(str(v) for v in class_label))
    code = {name: i for i, name in enumerate(labels)}
    codes = np.array([code[str(v)] for v in class_label], dtype=np.int64)
    floor_of_interval = interval_floors(class_t, codes, stamps)
    unused = [f for f in config.floors if f not in code]
    if unused:
        _warn(msgs, f"config floors {unused} do not appear in /floor/class")
    return labels, floor_of_interval


def build_problem(
    session: Session, config: RobotConfig, settings: CalibrationSettings
) -> Problem:
    """Arrange ``session`` for calibration; its ``source`` names the log in messages. Every
    time is since the log's start (:meth:`Session.rebased`): scan times are interpolated
    between wheel samples and moved by time offsets, which an absolute epoch time in float64
    (0.24 us steps) would round."""
    session = session.rebased()
    msgs: list[str] = []
    stamps, dphi = session_wheel_increments(session)
    labels, floor_of_interval = _floors(session, config, stamps, settings.min_floor_run_s, msgs)
    # Drop floors with no intervals at all (e.g. a label seen only before the wheels start).
    present = np.unique(floor_of_interval)
    if len(present) < len(labels):
        remap = -np.ones(len(labels), dtype=np.int64)
        remap[present] = np.arange(len(present))
        labels = [labels[i] for i in present]
        floor_of_interval = remap[floor_of_interval]

    missing = [j for j in config.lasers if j not in session.lasers]
    if missing:
        have = ", ".join(sorted(session.lasers)) or "none"
        raise ProblemError(
            f"{session.source}: laser(s) {', '.join(missing)} named in the config "
            f"{config.source} are not in the log (log has: {have})"
        )
    extra = [j for j in session.lasers if j not in config.lasers]
    if extra:
        _warn(msgs, f"lasers {extra} in the log are not in the config: not used")
    lasers = tuple(config.lasers)

    # A laser's time offset is in the vector when the config gives it bounds other than 0.
    timed = tuple(j for j in lasers if config.time_offset_bounds(j) != (0.0, 0.0))
    layout = ParameterLayout(tuple(labels), lasers, timed=timed)
    # (F, 3, 2) and (L, 3, 2): (min, max) of every parameter.
    wheel_bounds = np.array([[config.wheel_bounds(f)[k] for k in WHEEL_KEYS] for f in labels],
                            dtype=np.float64).reshape(len(labels), len(WHEEL_KEYS), 2)  # fmt: skip
    laser_bounds = np.array([[config.lasers[j][k] for k in LASER_KEYS] for j in lasers],
                            dtype=np.float64).reshape(len(lasers), len(LASER_KEYS), 2)  # fmt: skip
    if np.any(wheel_bounds[..., 0] <= 0):
        raise ConfigError(f"Could not use config {config.source}: wheel bounds must be positive")
    time_bounds = np.array([config.time_offset_bounds(j) for j in timed]).reshape(len(timed), 2)
    space = ParameterSpace(
        layout.floors,
        layout.lasers,
        layout.join(wheel_bounds[..., 0], laser_bounds[..., 0], time_bounds[:, 0]),
        layout.join(wheel_bounds[..., 1], laser_bounds[..., 1], time_bounds[:, 1]),
        layout.join(
            [config.nominal_wheels(f) for f in labels], [config.nominal_laser(j) for j in lasers],
            [config.nominal_time_offset(j) for j in timed],
        ),
        timed=timed,
    )

    rows = tuple(_LaserRows.of(j, session.lasers[j], stamps, settings, msgs) for j in lasers)
    settings = replace(settings, scan_step=scan_step_for(rows, settings.scan_step,
                                                         settings.search_scans,
                                                         settings.search_max_scans))
    scans = _select_scans(rows, stamps, settings, session.source)
    grid = _grid_for(space, settings, dphi, floor_of_interval, scans, stamps)
    return Problem(space, settings, stamps, dphi, floor_of_interval, scans, grid, msgs,
                   session.source, rows)  # fmt: skip


def scan_step_for(
    rows: tuple[_LaserRows, ...], step: int, at_least: int, at_most: int = 0, finest: int = 1
) -> int:
    """``step``, made smaller where needed for ``at_least`` scans of every laser (0: no
    minimum) but not below ``finest``, so that a short log keeps enough scans to
    constrain its parameters; then larger where needed for at most ``at_most`` scans of
    any laser (0: no maximum), so that a long log costs no more than that a stage."""
    if at_least > 0:
        fewest = min(len(r.inside) for r in rows)
        step = max(min(finest, step), min(step, fewest // at_least))
    if at_most > 0:
        most = max(len(r.inside) for r in rows)
        step = max(step, -(-most // at_most))
    return step


def _select_scans(
    lasers: tuple[_LaserRows, ...],
    wheel_t: np.ndarray,
    settings: CalibrationSettings,
    source: str,
) -> ScanSet:
    rows = []  # (laser index, stamp, ranges, cos, sin, segment)
    for j, laser in enumerate(lasers):
        picked = laser.inside[settings.scan_offset :: settings.scan_step]
        if len(picked) == 0:
            continue
        filtered, segments = laser.filtered(picked)
        angles = laser.scans.angles
        for k, ranges, seg in zip(picked, filtered, segments, strict=True):
            ok = np.isfinite(ranges)
            ok[np.arange(len(ok)) % settings.beam_step != 0] = False
            rows.append((j, float(laser.scans.stamps[k]), ranges[ok], np.cos(angles[ok]),
                         np.sin(angles[ok]), seg[ok]))  # fmt: skip
    per_laser = np.bincount([r[0] for r in rows], minlength=len(lasers)) if rows else None
    if per_laser is None or per_laser.min() < MIN_SCANS:
        counts = {
            laser.name: int(per_laser[i]) if per_laser is not None else 0
            for i, laser in enumerate(lasers)
        }
        raise ProblemError(
            f"{source}: too few usable scans for calibration ({counts} with scan_step "
            f"{settings.scan_step}; at least {MIN_SCANS} per laser are needed)"
        )
    rows.sort(key=lambda r: r[1])
    stamp = np.array([r[1] for r in rows])
    sample = np.clip(np.searchsorted(wheel_t, stamp, side="right") - 1, 0, len(wheel_t) - 2)
    span = wheel_t[sample + 1] - wheel_t[sample]
    frac = np.clip((stamp - wheel_t[sample]) / span, 0.0, 1.0)
    lengths = np.array([len(r[2]) for r in rows])
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    laser = np.array([r[0] for r in rows], dtype=np.int64)
    # Virtual scans: each scan of the first laser with the scans of the others near it in time.
    periods = np.array([scan_period(r.scans.stamps, r.scans.scan_time) for r in lasers])
    group = virtual_groups(laser, stamp, periods)
    return ScanSet(
        laser=laser,
        stamp=stamp,
        sample=sample.astype(np.int64),
        frac=frac,
        offsets=offsets.astype(np.int64),
        ranges=np.concatenate([r[2] for r in rows]).astype(np.float64),
        cos_a=np.concatenate([r[3] for r in rows]),
        sin_a=np.concatenate([r[4] for r in rows]),
        segment=np.concatenate([r[5] for r in rows]).astype(np.int64),
        group=group,
    )


def virtual_groups(laser: np.ndarray, stamp: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Group id per scan (the scans of one virtual scan): each scan of laser 0 leads a group;
    a scan of another laser joins the leader nearest in time if it is at most half its
    laser's scan ``period`` away, else it is a virtual scan of its own (numbered after the
    leaders'). Wider pairs would mix scans of different moments of the drive."""
    leaders = np.flatnonzero(laser == 0)
    group = np.empty(len(laser), dtype=np.int64)
    group[leaders] = np.arange(len(leaders))
    lead_t = stamp[leaders]
    alone = len(leaders)
    for s in np.flatnonzero(laser != 0):
        nearest = int(np.argmin(np.abs(lead_t - stamp[s]))) if len(leaders) else -1
        if nearest >= 0 and abs(lead_t[nearest] - stamp[s]) <= 0.5 * period[laser[s]]:
            group[s] = nearest
        else:
            group[s] = alone
            alone += 1
    return group


def _scan_positions(path: np.ndarray, scans: ScanSet) -> np.ndarray:
    """Robot pose at every selected scan, (S, 3), on ``path`` (the pose at every wheel
    sample)."""
    p0 = path[scans.sample]
    return p0 + scans.frac[:, None] * (path[scans.sample + 1] - p0)


def _wheel_corners(space: ParameterSpace, limit: int = 64) -> np.ndarray:
    """Corners of the wheel-parameter box (a seeded sample of them when there are many)."""
    wheels = space.wheel_slice
    n = wheels.stop
    if 2**n <= limit:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1
    else:
        bits = np.random.default_rng(0).integers(0, 2, (limit, n))
    corners = np.tile(space.midpoint, (len(bits), 1))
    corners[:, wheels] = np.where(bits == 1, space.upper[wheels], space.lower[wheels])
    return corners


def _grid_for(
    space: ParameterSpace,
    settings: CalibrationSettings,
    dphi: np.ndarray,
    floor_of_interval: np.ndarray,
    scans: ScanSet,
    wheel_t: np.ndarray,
) -> GridSpec:
    """A grid holding the nominal map, with room for the maps of other parameters.

    Every scan's robot position for the corners of the wheel bounds, and at the
    ends of the time offsets' bounds, must lie inside (a scan off the grid would
    be skipped and flatter the map), and the margin around the nominal map grows
    with how far those move the scans: small in a room, metres on a long open drive.
    """
    x = space.midpoint
    path = integrate(dphi, floor_of_interval, space.wheel_params(x))
    pose = _scan_positions(path, scans)
    xs, ys = [pose[:, 0]], [pose[:, 1]]
    lp = space.laser_params(x)
    for s in range(len(scans)):
        frame = laser_frame(*map(float, pose[s]), *map(float, lp[scans.laser[s]]))
        b = slice(scans.offsets[s], scans.offsets[s + 1])
        ex, ey = beam_end(*frame, scans.ranges[b], scans.cos_a[b], scans.sin_a[b])
        xs.append(ex)
        ys.append(ey)
    shift = 0.0
    for corner in _wheel_corners(space):
        other = _scan_positions(integrate(dphi, floor_of_interval, space.wheel_params(corner)),
                                scans)  # fmt: skip
        xs.append(other[:, 0])
        ys.append(other[:, 1])
        shift = max(shift, float(np.max(np.hypot(*(other[:, :2] - pose[:, :2]).T))))
    if space.timed:
        ends = space.time_slice
        for dt in (space.lower[ends].min(), space.upper[ends].max()):
            at = np.stack([np.interp(scans.stamp + dt, wheel_t, path[:, d]) for d in (0, 1)], 1)
            xs.append(at[:, 0])
            ys.append(at[:, 1])
            shift = max(shift, float(np.max(np.hypot(*(at - pose[:, :2]).T))))
    margin = max(GRID_MARGIN, 0.5 + shift)
    return GridSpec.around(np.concatenate(xs), np.concatenate(ys), margin, settings.resolution)
