"""Simulator configuration and the session simulation itself.

    cfg = SimConfig.default()           # the paper-like setup
    cfg.duration = 120.0
    session = simulate(cfg, seed=3)     # floorcal.log.session.Session with truth

Every random draw comes from generators seeded by (seed, stream), one stream
per part (plan, wheels, colour, each laser by name), so e.g. adding a laser
does not change the drive. See docs/simulator.md for the models.
"""

from __future__ import annotations

import math
import re
import zlib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from floorcal import __version__
from floorcal.errors import FloorcalError
from floorcal.log.session import FloorClasses, Session, WheelData
from floorcal.robot.calibration import WheelParams
from floorcal.robot.kinematics import wheel_increments
from floorcal.sim.colour import (
    MATERIAL_NAMES,
    MATERIALS,
    SCALINGS,
    ColourSensorConfig,
    Material,
    simulate_colour,
)
from floorcal.sim.laser import LaserMount, UrgModel, simulate_laser
from floorcal.sim.trajectory import (
    PlanningError,
    TrajectoryConfig,
    TruePath,
    plan_trajectory,
    render_path,
)
from floorcal.sim.world import (
    World,
    builtin_world_hint,
    builtin_world_names,
    builtin_world_path,
    default_world,
    load_world,
    single_floor_world,
)
from floorcal.yaml_file import first_unknown, read_yaml, unknown

SIMULATOR_VERSION = "1"  # bump when the models change what a seed produces
MAX_DURATION = 3600.0  # s; the 1 ms truth grid costs ~70 B per step
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

# Seed streams, fixed so each part's randomness is independent of the others.
_STREAM_PLAN, _STREAM_WHEELS, _STREAM_COLOUR, _STREAM_LASER = 1, 2, 3, 4


class SimError(FloorcalError):
    """A simulator configuration that cannot be used; one-line message."""


# The paper's Table III, dataset 1, for the two floors it drove on. The other
# four materials have invented values of the same order (harder floors: wheels
# sink less, so larger effective radii) so any of the six can be driven on.
DEFAULT_FLOORS: dict[str, WheelParams] = {
    "carpet1": WheelParams(0.0945349, 0.0960021, 2.79122),
    "blue_rubber": WheelParams(0.0961968, 0.0973374, 2.80303),
    "lino": WheelParams(0.0958, 0.0969, 2.7990),
    "carpet2": WheelParams(0.0947, 0.0961, 2.7895),
    "marble": WheelParams(0.0963, 0.0975, 2.8060),
    "carpet3": WheelParams(0.0950, 0.0964, 2.7930),
}

# Table III, dataset 1; the two lasers start 12 ms and 57 ms into the session
# so their scans are never simultaneous.
DEFAULT_LASERS: tuple[LaserMount, ...] = (
    LaserMount("laser1", 0.070456, -0.13935, -0.799576, time_offset=0.012),
    LaserMount("laser2", -0.203149, 0.133731, 2.2913, time_offset=0.057),
)


@dataclass(frozen=True)
class EncoderConfig:
    """Wheel encoders published as /wheels (JointState)."""

    rate_hz: float = 50.0
    ticks_per_rev: int = 2000  # counts per wheel revolution after quadrature
    slip_std: float = 0.0005  # m per sqrt(m) of wheel travel, zero-mean slip
    stamp_jitter_s: float = 0.0005  # std of the host's stamp jitter
    publish_velocity: bool = True  # fill JointState.velocity (rad/s)


@dataclass
class SimConfig:
    """Everything a simulated session depends on besides the seed."""

    world: World = field(default_factory=default_world)
    duration: float = 350.0  # s, the paper's dataset length
    epoch: float = 1_700_000_000.0  # s, stamp of session time 0
    fine_step: float = 0.001  # s, truth integration step
    floors: dict[str, WheelParams] = field(default_factory=lambda: dict(DEFAULT_FLOORS))
    lasers: list[LaserMount] = field(default_factory=lambda: list(DEFAULT_LASERS))
    laser_model: UrgModel = field(default_factory=UrgModel)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    colour: ColourSensorConfig = field(default_factory=ColourSensorConfig)
    materials: dict[str, Material] = field(default_factory=lambda: dict(MATERIALS))
    floor_class_rate_hz: float = 10.0

    @classmethod
    def default(cls) -> SimConfig:
        """The paper-like setup: 350 s in the 4 m x 5 m two-floor room, two URG-04LX."""
        return cls()

    @classmethod
    def from_yaml(cls, path: str | Path, base: SimConfig | None = None) -> SimConfig:
        """Overrides from a YAML file on top of ``base`` (default: :meth:`default`)."""
        path = Path(path)
        data = read_yaml(path, SimError, "simulator config")
        return cls.from_dict(data or {}, source=str(path), base=base, root=path.parent)

    @classmethod
    def from_dict(
        cls,
        data: Any,
        source: str = "<config>",
        base: SimConfig | None = None,
        root: Path | None = None,
    ) -> SimConfig:
        """Overrides from parsed YAML; see docs/simulator.md for the keys."""
        try:
            config = _apply_overrides(base or cls.default(), data, root or Path.cwd())
            config.validate()
        except SimError as exc:
            raise SimError(f"{source}: {exc}") from None
        return config

    def validate(self) -> None:
        """Raise :class:`SimError` naming the first bad value."""
        _check(0 < self.duration <= MAX_DURATION, f"duration must be in (0, {MAX_DURATION:g}] s")
        _check(math.isfinite(self.epoch) and self.epoch >= 0, "epoch must be a time >= 0 s")
        _check(0 < self.fine_step <= 0.005, "fine_step must be in (0, 0.005] s")
        _check(self.floor_class_rate_hz > 0, "floor_class_rate_hz must be > 0")
        for label in self.world.labels:
            _check(
                label in self.floors,
                f"no odometry truth for floor '{label}' of world '{self.world.name}' "
                f"(add it under floors:)",
            )
        for label, truth in self.floors.items():
            for name in ("left_radius", "right_radius", "inv_separation"):
                value = getattr(truth, name)
                _check(math.isfinite(value) and value > 0, f"floors.{label}.{name} must be > 0")
        _check(len(self.lasers) > 0, "at least one laser is needed")
        names = [m.name for m in self.lasers]
        for mount in self.lasers:
            _check(bool(_NAME.match(mount.name)), f"laser name '{mount.name}' is not a ROS name")
            _check(names.count(mount.name) == 1, f"laser name '{mount.name}' is used twice")
            for value in (mount.x, mount.y, mount.yaw, mount.time_offset):
                _check(math.isfinite(value), f"lasers.{mount.name} has a non-finite value")
            _check(
                0 <= mount.time_offset < self.laser_model.scan_period,
                f"lasers.{mount.name}.time_offset must be in [0, scan_period)",
            )
            _check(
                math.isfinite(mount.latency) and 0 <= mount.latency < 1.0,
                f"lasers.{mount.name}.latency must be in [0, 1) s, got {mount.latency:g}",
            )
        lm = self.laser_model
        _check(lm.beam_count >= 1, "laser_model.beam_count must be >= 1")
        _check(0 <= lm.range_min < lm.range_max, "laser_model needs 0 <= range_min < range_max")
        _check(lm.scan_period > 0, "laser_model.scan_period must be > 0")
        for name in ("near_error", "far_error", "range_resolution", "stamp_jitter_s"):
            _check(getattr(lm, name) >= 0, f"laser_model.{name} must be >= 0")
        for name in ("dropout_probability", "grazing_dropout_probability"):
            _check(0 <= getattr(lm, name) <= 1, f"laser_model.{name} must be in [0, 1]")
        enc = self.encoder
        _check(enc.rate_hz > 0, "encoder.rate_hz must be > 0")
        _check(enc.ticks_per_rev >= 1, "encoder.ticks_per_rev must be >= 1")
        _check(enc.slip_std >= 0, "encoder.slip_std must be >= 0")
        _check(enc.stamp_jitter_s >= 0, "encoder.stamp_jitter_s must be >= 0")
        _validate_trajectory(self.trajectory)
        _validate_colour(self.colour, self.trajectory)
        for name, material in self.materials.items():
            _check(name in MATERIAL_NAMES, f"unknown material '{name}'")
            for band in ("red", "green", "blue"):
                _check(
                    0 < material.reflectance(band) <= 1,
                    f"materials.{name}.{band} must be in (0, 1]",
                )
            _check(material.texture >= 0 and material.chroma >= 0, f"materials.{name}: texture < 0")
            _check(material.texture_length > 0, f"materials.{name}.texture_length must be > 0")


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise SimError(message)


def _validate_trajectory(t: TrajectoryConfig) -> None:
    _check(t.robot_radius > 0 and t.clearance_margin >= 0, "trajectory: bad robot size")
    _check(
        0 < t.min_speed <= t.max_speed < 0.1, "trajectory needs 0 < min_speed <= max_speed < 0.1"
    )
    _check(t.max_wheel_speed > 0, "trajectory.max_wheel_speed must be > 0")
    _check(0 < t.min_turn_rate <= t.max_turn_rate, "trajectory needs 0 < min_turn_rate <= max")
    _check(t.ramp_time > 0 and t.track_width > 0, "trajectory: ramp_time, track_width > 0")
    _check(0 <= t.min_pause <= t.max_pause and t.start_pause >= 0, "trajectory: bad pauses")
    _check(0 < t.min_straight <= t.max_straight, "trajectory: bad straight lengths")
    _check(0 < t.min_arc_radius <= t.max_arc_radius, "trajectory: bad arc radii")
    _check(0 < t.min_arc_angle <= t.max_arc_angle, "trajectory: bad arc angles")
    _check(t.max_arc_length >= t.min_arc_radius * t.min_arc_angle, "trajectory: max_arc_length")
    _check(0 < t.min_spin_angle <= t.max_spin_angle, "trajectory: bad spin angles")
    _check(t.candidates_per_kind >= 1, "trajectory.candidates_per_kind must be >= 1")


def _validate_colour(c: ColourSensorConfig, t: TrajectoryConfig) -> None:
    _check(c.rate_hz > 0, "colour.rate_hz must be > 0")
    _check(
        any(abs(c.scaling - s) < 1e-12 for s in SCALINGS),
        f"colour.scaling must be one of {', '.join(f'{s:g}' for s in SCALINGS)} "
        f"(S0/S1 = 2 %, 20 %, 100 %), got {c.scaling:g}",
    )
    _check(
        0 < c.gate_time_s <= 1.0 / (4.0 * c.rate_hz),
        "colour.gate_time_s must be > 0 and fit four filters into one period",
    )
    _check(
        math.hypot(c.mount_x, c.mount_y) < t.robot_radius,
        "colour sensor mount must be under the robot (inside robot_radius)",
    )
    _check(c.mount_height > 0 and c.height_std >= 0, "colour: bad mount height")
    _check(c.height_std < c.mount_height / 4, "colour.height_std must be < mount_height / 4")
    _check(c.footprint_radius > 0, "colour.footprint_radius must be > 0")
    _check(c.height_time_constant_s > 0 and c.led_drift_time_constant_s > 0, "colour: bad tau")
    for name in ("gain_noise", "additive_noise_hz", "led_drift_std", "dark_hz", "stamp_jitter_s"):
        _check(getattr(c, name) >= 0, f"colour.{name} must be >= 0")
    for band in ("red", "green", "blue", "clear"):
        _check(c.white_hz(band) > 0, f"colour.white_{band}_hz must be > 0")
        _check(c.ambient_hz(band) >= 0, f"colour.ambient_{band}_hz must be >= 0")
    _check(c.led_off_every >= 0 and c.texture_waves >= 1, "colour: bad led_off_every/texture")
    _check(0 <= c.time_offset_s < 1.0 / c.rate_hz, "colour.time_offset_s must be < one period")


# ---------------------------------------------------------------- YAML overrides

_Dataclass = TypeVar("_Dataclass")
_TOP_KEYS = {
    "world", "single_floor", "duration", "epoch", "fine_step", "floor_class_rate_hz",
    "floors", "lasers", "laser_model", "encoder", "trajectory", "colour", "materials",
}  # fmt: skip


def _coerce(value: Any, like: Any, where: str) -> Any:
    """``value`` as the type of the current setting ``like``."""
    if isinstance(like, bool):
        if not isinstance(value, bool):
            raise SimError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(like, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SimError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(like, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SimError(f"{where} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise SimError(f"{where} must be finite, got {value!r}")
        return float(value)
    if isinstance(like, str):
        if not isinstance(value, str):
            raise SimError(f"{where} must be a string, got {value!r}")
        return value
    raise SimError(f"{where} cannot be set from YAML")


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SimError(f"{where} must be a mapping, got {type(value).__name__}")
    return value


def _override(obj: _Dataclass, data: Any, where: str, skip: tuple[str, ...] = ()) -> _Dataclass:
    """A copy of dataclass ``obj`` with the scalar fields named in ``data`` replaced."""
    known = [f.name for f in fields(obj) if f.name not in skip]  # type: ignore[arg-type]
    data = _mapping(data, where)
    message = first_unknown(data, known)
    if message:
        raise SimError(f"{where}: {message}")
    changes = {}
    for key, value in data.items():
        changes[key] = _coerce(value, getattr(obj, key), f"{where}.{key}")
    return replace(obj, **changes)  # type: ignore[type-var]


def _resolve_world(value: Any, root: Path) -> World:
    if not isinstance(value, str) or not value:
        raise SimError(f"world must be a built-in world name or a file path, got {value!r}")
    if value in builtin_world_names():
        return load_world(builtin_world_path(value))
    path = Path(value)
    if not path.is_absolute():
        if not (root / path).exists() and path.name == value and not path.suffix:
            raise SimError(f"world: no such built-in world or world file '{value}' "
                           f"{builtin_world_hint(value)}")  # fmt: skip
        path = root / path
    return load_world(path)


def _apply_overrides(base: SimConfig, data: Any, root: Path) -> SimConfig:
    data = _mapping(data, "config")
    message = first_unknown(data, _TOP_KEYS)
    if message:
        raise SimError(message)
    config = replace(
        base, floors=dict(base.floors), lasers=list(base.lasers), materials=dict(base.materials)
    )
    if "world" in data:
        config.world = _resolve_world(data["world"], root)
    if data.get("single_floor") is not None:
        material = data["single_floor"]
        if material not in MATERIAL_NAMES:
            raise SimError(f"single_floor: {unknown(str(material), MATERIAL_NAMES, 'material')}")
        config.world = single_floor_world(config.world, material)
    for key in ("duration", "epoch", "fine_step", "floor_class_rate_hz"):
        if key in data:
            setattr(config, key, _coerce(data[key], getattr(config, key), key))
    for label, values in _mapping(data.get("floors", {}), "floors").items():
        values = dict(_mapping(values, f"floors.{label}"))
        if "separation" in values:
            if "inv_separation" in values:
                raise SimError(f"floors.{label}: give separation or inv_separation, not both")
            separation = _coerce(values.pop("separation"), 0.0, f"floors.{label}.separation")
            if separation <= 0:
                raise SimError(f"floors.{label}.separation must be > 0")
            values["inv_separation"] = 1.0 / separation
        current = config.floors.get(label)
        if current is None:
            missing = {"left_radius", "right_radius", "inv_separation"} - set(values)
            if missing:
                raise SimError(f"floors.{label}: missing key '{sorted(missing)[0]}'")
            current = WheelParams(1.0, 1.0, 1.0)
        config.floors[label] = _override(current, values, f"floors.{label}")
    for key in ("laser_model", "encoder", "trajectory", "colour"):
        if key in data:
            setattr(config, key, _override(getattr(config, key), data[key], key))
    if "lasers" in data:  # replaces the whole set
        lasers = _mapping(data["lasers"], "lasers")
        period = config.laser_model.scan_period
        config.lasers = []
        for i, (name, values) in enumerate(lasers.items()):
            values = _mapping(values, f"lasers.{name}")
            for key in ("x", "y", "yaw"):
                if key not in values:
                    raise SimError(f"lasers.{name}: missing key '{key}'")
            # Unsynchronised by default: spread the first stamps over one period.
            offset = (0.012 + i * period / len(lasers)) % period
            template = LaserMount(str(name), 0.0, 0.0, 0.0, time_offset=offset)
            config.lasers.append(_override(template, values, f"lasers.{name}", skip=("name",)))
    for name, values in _mapping(data.get("materials", {}), "materials").items():
        if name not in config.materials:
            raise SimError(f"materials: {unknown(str(name), config.materials, 'material')}")
        config.materials[name] = _override(
            config.materials[name], values, f"materials.{name}", skip=("name",)
        )
    return config


# ---------------------------------------------------------------- simulation


@dataclass(eq=False)
class SimResult:
    """A simulated session plus the ground truth that is too big for Session.truth."""

    session: Session
    path: TruePath  # true motion on the fine grid
    ideal_wheel_angles: np.ndarray  # (n+1, 2) rad on the fine grid, without slip
    measured_wheel_angles: np.ndarray  # (n+1, 2) rad on the fine grid, with slip


def _rng(seed: int, stream: int, name: str = "") -> np.random.Generator:
    return np.random.default_rng([seed, stream, zlib.crc32(name.encode())])


def simulate_wheels(
    path: TruePath,
    floor_truths: list[WheelParams],
    encoder: EncoderConfig,
    duration: float,
    epoch: float,
    rng: np.random.Generator,
) -> tuple[WheelData, np.ndarray, np.ndarray]:
    """Encoder readings at ``encoder.rate_hz`` and the ideal / slipping wheel angles.

    Slip: each wheel's travel per fine step, ds = |dphi| R, gets an error
    N(0, slip_std^2 ds), so the error is a random walk in distance travelled.
    """
    left = np.array([f.left_radius for f in floor_truths])[path.label_index]
    right = np.array([f.right_radius for f in floor_truths])[path.label_index]
    inv_sep = np.array([f.inv_separation for f in floor_truths])[path.label_index]
    dphi_left, dphi_right = wheel_increments(path.v, path.w, path.dt, left, right, inv_sep)
    ideal = np.stack([dphi_left, dphi_right], axis=1)
    radius = np.stack([left, right], axis=1)
    slip_m = encoder.slip_std * np.sqrt(np.abs(ideal) * radius) * rng.standard_normal(ideal.shape)
    measured = ideal + slip_m / radius
    zero = np.zeros((1, 2))
    ideal_angles = np.concatenate([zero, np.cumsum(ideal, axis=0)])
    measured_angles = np.concatenate([zero, np.cumsum(measured, axis=0)])

    period = 1.0 / encoder.rate_hz
    times = period * np.arange(int(np.floor(duration / period + 1e-9)) + 1)
    if encoder.stamp_jitter_s > 0:
        jitter = rng.normal(0.0, encoder.stamp_jitter_s, len(times))
        times = np.clip(times + np.clip(jitter, -period / 4, period / 4), 0.0, duration)
    grid = path.times
    angle = np.stack([np.interp(times, grid, measured_angles[:, k]) for k in range(2)], axis=1)
    tick = 2.0 * np.pi / encoder.ticks_per_rev
    phase = rng.uniform(0.0, tick, 2)  # where within a tick each wheel starts
    counts = np.floor((angle + phase) / tick) - np.floor(phase / tick)
    velocity = None
    if encoder.publish_velocity:
        # Mean rate over the interval ending at each sample, as a controller reports it.
        velocity = np.zeros_like(angle)
        velocity[1:] = np.diff(angle, axis=0) / np.diff(times)[:, None]
    wheels = WheelData(stamps=epoch + times, position=counts * tick, velocity=velocity)
    return wheels, ideal_angles, measured_angles


def simulate_floor_classes(
    world: World, path: TruePath, rate_hz: float, duration: float, epoch: float
) -> FloorClasses:
    """True floor under the robot origin at a fixed rate (class_id = label index)."""
    period = 1.0 / rate_hz
    times = period * np.arange(int(np.floor(duration / period + 1e-9)) + 1)
    x, y, _ = path.pose_at(times)
    index = world.label_index_at(np.stack([x, y], axis=1))
    labels = np.array(world.labels)[index]
    return FloorClasses(stamps=epoch + times, class_id=index.astype(np.uint8), labels=labels)


def simulate_detailed(config: SimConfig, seed: int = 0) -> SimResult:
    """:func:`simulate` plus the fine-grid ground truth (for tests and evaluation)."""
    config.validate()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimError(f"seed must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    world = config.world
    try:
        plan = plan_trajectory(world, config.trajectory, config.duration, _rng(seed, _STREAM_PLAN))
    except PlanningError as exc:
        raise SimError(str(exc)) from None
    path = render_path(plan, world, config.duration, config.fine_step)
    off_floor = np.flatnonzero(path.label_index < 0)
    if len(off_floor):
        k = off_floor[0]
        raise SimError(
            f"world '{world.name}': the robot drove off every floor region at "
            f"({path.x[k]:.2f}, {path.y[k]:.2f}); its regions must cover the room"
        )
    truths = [config.floors[label] for label in world.labels]
    wheels, ideal, measured = simulate_wheels(
        path, truths, config.encoder, config.duration, config.epoch, _rng(seed, _STREAM_WHEELS)
    )
    lasers = {
        mount.name: simulate_laser(
            world,
            mount,
            config.laser_model,
            path,
            config.duration,
            config.epoch,
            _rng(seed, _STREAM_LASER, mount.name),
        )
        for mount in config.lasers
    }
    colour = simulate_colour(
        world,
        config.colour,
        path,
        config.duration,
        config.epoch,
        _rng(seed, _STREAM_COLOUR),
        config.materials,
    )
    floor_class = simulate_floor_classes(
        world, path, config.floor_class_rate_hz, config.duration, config.epoch
    )
    session = Session(
        wheels=wheels,
        lasers=lasers,
        colour=colour,
        floor_class=floor_class,
        info=_session_info(config, seed, len(plan.primitives)),
        truth=_truth(config, plan.start),
    )
    return SimResult(session, path, ideal, measured)


def simulate(config: SimConfig, seed: int = 0) -> Session:
    """A simulated session with wheels, lasers, colour, floor classes, info and truth."""
    return simulate_detailed(config, seed).session


def _session_info(config: SimConfig, seed: int, primitive_count: int) -> dict[str, Any]:
    """Flat facts for the ``floorcal.session`` metadata (all str / int / float / bool)."""
    world = config.world
    return {
        "source": "simulator",
        "simulator": "floorcal.sim",
        "simulator_version": f"{__version__}+sim{SIMULATOR_VERSION}",
        "seed": seed,
        "world": world.name,
        "world_source": world.source,
        "floor_labels": ",".join(world.labels),
        "duration_s": config.duration,
        "epoch": config.epoch,
        "robot": "simulated differential drive (Pioneer 2DX-like)",
        "wheel_rate_hz": config.encoder.rate_hz,
        "encoder_ticks_per_rev": config.encoder.ticks_per_rev,
        "slip_std_m_per_sqrt_m": config.encoder.slip_std,
        "lasers": ",".join(m.name for m in config.lasers),
        "laser_model": "Hokuyo URG-04LX",
        "laser_rate_hz": 1.0 / config.laser_model.scan_period,
        "colour_sensor": "TCS230",
        "colour_rate_hz": config.colour.rate_hz,
        "colour_scaling": config.colour.scaling,
        "colour_gate_time_s": config.colour.gate_time_s,
        "floor_class_rate_hz": config.floor_class_rate_hz,
        "motion_primitives": primitive_count,
    }


def _truth(config: SimConfig, start: tuple[float, float, float]) -> dict[str, Any]:
    """True parameters in calibration.json's shape, plus a few small facts."""
    world = config.world
    return {
        "floors": {label: config.floors[label].to_dict() for label in world.labels},
        "lasers": {m.name: m.as_dict() for m in config.lasers},
        "encoder_ticks_per_rev": config.encoder.ticks_per_rev,
        "floor_materials": dict(world.materials),
        "colour_sensor_mount": {"x": config.colour.mount_x, "y": config.colour.mount_y},
        "start_pose": {"x": start[0], "y": start[1], "yaw": start[2]},
        "world": world.name,
    }
