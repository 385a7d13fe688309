"""Hokuyo URG-04LX model: exact ray casting from each laser's own origin.

Each scan is a snapshot: all beams are cast from the laser pose at the scan's
measurement time (the real sensor sweeps for ~0.1 s; at < 0.1 m/s that would
smear a scan by < 1 cm, which this model deliberately leaves out so scans are
exactly consistent with the pose at one instant). A laser's ``latency`` is how
much later than that instant its ``header.stamp`` is (a driver stamps a scan
when it arrives); with the default 0 the scan is exactly consistent with the
pose at its stamp. The robot's own body does not occlude the beams.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from floorcal.log.session import LaserScans

if TYPE_CHECKING:
    from floorcal.sim.trajectory import TruePath
    from floorcal.sim.world import World

URG_STEP = 2.0 * np.pi / 1024.0  # rad, one encoder step of the URG-04LX mirror

# Rays x segments per ray-casting chunk; bounds memory to ~100 MB of temporaries.
_CHUNK_ELEMENTS = 1_500_000


@dataclass(frozen=True)
class LaserMount:
    """A laser's name (= LaserScan frame_id), pose in the robot frame and timing."""

    name: str
    x: float  # m
    y: float  # m
    yaw: float  # rad
    time_offset: float = 0.0  # s, first scan's measurement after session start
    latency: float = 0.0  # s, each scan is stamped this long after it was measured

    def as_dict(self) -> dict[str, float]:
        """The true pose in calibration.json's shape; with a latency, its ``time_offset``
        (scans measured ``time_offset`` after their stamps, so -latency)."""
        out = {"x": self.x, "y": self.y, "yaw": self.yaw}
        if self.latency > 0:
            out["time_offset"] = -self.latency
        return out


@dataclass(frozen=True)
class UrgModel:
    """URG-04LX data-sheet figures and the simulator's error model."""

    beam_count: int = 681
    first_step: int = -340  # angle_min = first_step * URG_STEP (about -119.5 deg)
    range_min: float = 0.02  # m
    range_max: float = 4.0  # m
    scan_period: float = 0.1  # s (10 Hz)
    near_limit: float = 1.0  # m: accuracy is absolute up to here, relative beyond
    near_error: float = 0.010  # m, data sheet +-10 mm, taken as two standard deviations
    far_error: float = 0.01  # fraction of range, data sheet +-1 %, as two std
    range_resolution: float = 0.001  # m, reported ranges are whole millimetres
    dropout_probability: float = 0.002  # random NaN returns per beam
    grazing_angle: float = 1.40  # rad (~80 deg) incidence beyond which returns get weak
    grazing_dropout_probability: float = 0.3  # NaN probability beyond the grazing angle
    stamp_jitter_s: float = 0.0005  # std of the host's stamp jitter

    @property
    def angle_min(self) -> float:
        return self.first_step * URG_STEP

    @property
    def angles(self) -> np.ndarray:
        """Beam bearings in the laser frame, rad."""
        return self.angle_min + URG_STEP * np.arange(self.beam_count)


def cast_rays(
    world: World, origins: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact first hit of rays against the world's segments and circles.

    ``origins`` (S, 2) m, ``directions`` (S, B) rad in the world frame. Returns
    ranges (S, B) (inf where nothing is hit) and the cosine of the incidence
    angle at the hit (1 = head on, 0 = grazing).
    """
    segments = world.segments
    circles = world.circles
    count = len(segments) + len(circles)
    rays_per_origin = directions.shape[1]
    chunk = max(1, _CHUNK_ELEMENTS // max(1, rays_per_origin * count))
    ranges = np.empty(directions.shape)
    cos_incidence = np.empty(directions.shape)
    a = segments[:, :2]
    edge = segments[:, 2:] - a
    edge_length = np.hypot(edge[:, 0], edge[:, 1])
    for start in range(0, len(origins), chunk):
        rows = slice(start, start + chunk)
        r, c = _cast_chunk(origins[rows], directions[rows], a, edge, edge_length, circles)
        ranges[rows] = r
        cos_incidence[rows] = c
    return ranges, cos_incidence


def _cast_chunk(
    origins: np.ndarray,
    angles: np.ndarray,
    a: np.ndarray,
    edge: np.ndarray,
    edge_length: np.ndarray,
    circles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    dx = np.cos(angles)[..., None]  # (S, B, 1)
    dy = np.sin(angles)[..., None]
    # Ray o + t d meets segment a + u e where t = (w x e) / (d x e), u = (w x d) / (d x e),
    # w = a - o. (w x e) does not depend on the beam, so it is per (scan, segment).
    wx = (a[None, :, 0] - origins[:, 0, None])[:, None, :]  # (S, 1, M)
    wy = (a[None, :, 1] - origins[:, 1, None])[:, None, :]
    w_cross_e = wx * edge[:, 1] - wy * edge[:, 0]
    denom = dx * edge[:, 1] - dy * edge[:, 0]  # (S, B, M)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = w_cross_e / denom
        u = (wx * dy - wy * dx) / denom
    hit = (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    nearest = np.argmin(t, axis=2)[..., None]
    best = np.take_along_axis(t, nearest, axis=2)[..., 0]
    # |d x e| / |e| = |sin(beam, edge)| = cos(incidence on the edge's normal).
    cos_inc = (
        np.abs(np.take_along_axis(denom, nearest, axis=2)[..., 0]) / edge_length[nearest[..., 0]]
    )
    for cx, cy, radius in circles:
        mx = (origins[:, 0] - cx)[:, None]
        my = (origins[:, 1] - cy)[:, None]
        b = dx[..., 0] * mx + dy[..., 0] * my  # d . (o - c)
        disc = b * b - (mx * mx + my * my - radius * radius)
        with np.errstate(invalid="ignore"):
            tc = -b - np.sqrt(disc)
        tc = np.where((disc >= 0.0) & (tc > 1e-9), tc, np.inf)
        closer = tc < best
        if closer.any():
            # Normal at the hit is (o + t d - c) / r; incidence cos = |d . n|.
            cos_c = np.abs(b + tc) / radius
            best = np.where(closer, tc, best)
            cos_inc = np.where(closer, cos_c, cos_inc)
    return best, np.clip(cos_inc, 0.0, 1.0)


def scan_stamps(
    model: UrgModel, time_offset: float, duration: float, rng: np.random.Generator
) -> np.ndarray:
    """Scan measurement times in s from session start: offset + k period (+ jitter),
    within duration."""
    count = int(np.floor((duration - time_offset) / model.scan_period + 1e-9)) + 1
    times = time_offset + model.scan_period * np.arange(max(count, 0))
    if model.stamp_jitter_s > 0:
        jitter = rng.normal(0.0, model.stamp_jitter_s, len(times))
        times = times + np.clip(jitter, -model.scan_period / 4, model.scan_period / 4)
    return times[(times >= 0.0) & (times <= duration)]


def range_sigma(model: UrgModel, true_range: np.ndarray) -> np.ndarray:
    """Standard deviation (m) of a range reading: data-sheet accuracy halved."""
    return np.where(
        true_range <= model.near_limit,
        model.near_error / 2.0,
        model.far_error / 2.0 * true_range,
    )


def simulate_laser(
    world: World,
    mount: LaserMount,
    model: UrgModel,
    path: TruePath,
    duration: float,
    epoch: float,
    rng: np.random.Generator,
) -> LaserScans:
    """All scans of one laser over the session, stamped ``mount.latency`` after they
    were measured."""
    times = scan_stamps(model, mount.time_offset, duration, rng)  # measurement times
    x, y, yaw = path.pose_at(times)
    c, s = np.cos(yaw), np.sin(yaw)
    origins = np.stack([x + c * mount.x - s * mount.y, y + s * mount.x + c * mount.y], axis=1)
    directions = (yaw + mount.yaw)[:, None] + model.angles[None, :]
    true_range, cos_incidence = cast_rays(world, origins, directions)

    with np.errstate(invalid="ignore"):
        sigma = range_sigma(model, true_range)
        noisy = true_range + sigma * rng.standard_normal(true_range.shape)
        measured = np.round(noisy / model.range_resolution) * model.range_resolution
    measured[~np.isfinite(true_range) | (true_range > model.range_max)] = np.inf
    measured[np.isfinite(measured) & (measured > model.range_max)] = np.inf
    measured[measured < model.range_min] = np.nan
    grazing = cos_incidence < np.cos(model.grazing_angle)
    drop_probability = np.where(
        grazing, model.grazing_dropout_probability, model.dropout_probability
    )
    dropped = rng.uniform(size=measured.shape) < drop_probability
    measured[dropped & np.isfinite(measured)] = np.nan

    # Every random draw above is made for all measured scans, so the kept ones do not
    # depend on the latency. A scan stamped after the session's end is dropped: the
    # recording stops at ``duration`` (the wheels' last sample), so it would not be
    # in the log, and a stamp beyond the wheel data could not be matched to odometry.
    stamps = times + mount.latency
    kept = stamps <= duration
    return LaserScans(
        frame_id=mount.name,
        stamps=epoch + stamps[kept],
        ranges=measured[kept].astype(np.float32),
        angle_min=model.angle_min,
        angle_increment=URG_STEP,
        range_min=model.range_min,
        range_max=model.range_max,
        scan_time=model.scan_period,
        time_increment=0.0,  # snapshot model: all beams at one instant
    )
