"""Robot config and calibration settings, with their checks (docs/robot_config.md).

The robot config gives search bounds: odometry bounds shared by all floors
(``odometry``), per-floor overrides (``floors``) and laser pose bounds
(``lasers``, keyed by LaserScan frame_id). An optional ``calibration`` section
overrides the settings of the chosen preset (see :data:`PRESETS`). A key that
is not one of these is refused with the nearest valid one named
(:func:`floorcal.yaml_file.first_unknown`): a typo never passes silently.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from floorcal.calib.objectives import AUTO, OBJECTIVES
from floorcal.errors import FloorcalError
from floorcal.robot.calibration import LASER_KEYS, TIME_OFFSET, WHEEL_KEYS
from floorcal.yaml_file import first_unknown, read_yaml, suggestion

SECTIONS = ("odometry", "floors", "lasers", "nominal", "calibration")
LASER_OPTIONAL_KEYS = (TIME_OFFSET,)


class ConfigError(FloorcalError):
    """A robot config or setting that cannot be used; the message names the file and key."""


Bounds = tuple[float, float]


@dataclass
class RobotConfig:
    """Search bounds of every parameter, as read from the robot YAML."""

    odometry: dict[str, Bounds]
    floors: dict[str, dict[str, Bounds]]
    lasers: dict[str, dict[str, Bounds]]
    calibration: dict[str, Any] = field(default_factory=dict)
    source: str = "built-in default robot"
    # The parameters a result is compared with (``nominal:``, same shape as the bounds'
    # sections with one number per key); a parameter not given is its box midpoint.
    nominal: dict[str, dict[str, Any]] = field(default_factory=dict)

    def wheel_bounds(self, floor: str) -> dict[str, Bounds]:
        """Bounds of (Rl, Rr, l) on ``floor``: the shared ones with its overrides."""
        return {**self.odometry, **self.floors.get(floor, {})}

    def nominal_wheels(self, floor: str) -> tuple[float, ...]:
        """Nominal (Rl, Rr, l) on ``floor``: given, else the middle of its bounds."""
        given = {**self.nominal.get("odometry", {}),
                 **self.nominal.get("floors", {}).get(floor, {})}  # fmt: skip
        bounds = self.wheel_bounds(floor)
        return tuple(given.get(k, 0.5 * sum(bounds[k])) for k in WHEEL_KEYS)

    def nominal_laser(self, laser: str) -> tuple[float, ...]:
        """Nominal (x, y, yaw) of ``laser``: given, else the middle of its bounds."""
        given = self.nominal.get("lasers", {}).get(laser, {})
        bounds = self.lasers[laser]
        return tuple(given.get(k, 0.5 * sum(bounds[k])) for k in LASER_KEYS)

    def time_offset_bounds(self, laser: str) -> Bounds:
        """Bounds of ``laser``'s time offset (s); (0, 0) when the config gives none."""
        return self.lasers[laser].get(TIME_OFFSET, (0.0, 0.0))

    def all_fixed(self) -> bool:
        """Whether every bound the config gives is a point (min = max): then every
        parameter of any log is fixed, and there is nothing to calibrate."""
        sections = [self.odometry, *self.floors.values(), *self.lasers.values()]
        return all(lo == hi for bounds in sections for lo, hi in bounds.values())

    def time_offset_given(self, laser: str) -> bool:
        """Whether the config gives ``laser``'s time offset bounds (``[0, 0]``: none, fixed)."""
        return TIME_OFFSET in self.lasers[laser]

    def with_time_offsets(self, bounds: dict[str, Bounds]) -> RobotConfig:
        """A copy with the time offset bounds of the lasers in ``bounds``, their nominal
        offset the config's or 0 (the stamps as they are), even outside the bounds."""
        lasers = {j: {**pose, TIME_OFFSET: bounds[j]} if j in bounds else dict(pose)
                  for j, pose in self.lasers.items()}  # fmt: skip
        given = self.nominal.get("lasers", {})
        nominal_lasers = {j: {TIME_OFFSET: 0.0, **given.get(j, {})} if j in bounds
                          else dict(given.get(j, {})) for j in self.lasers}  # fmt: skip
        return replace(self, lasers=lasers, nominal={**self.nominal, "lasers": nominal_lasers})

    def nominal_time_offset(self, laser: str) -> float:
        """Nominal time offset of ``laser``: given, else 0 (the stamps as they are) if its
        bounds hold 0, else the middle of its bounds."""
        given = self.nominal.get("lasers", {}).get(laser, {})
        lo, hi = self.time_offset_bounds(laser)
        return given.get(TIME_OFFSET, 0.0 if lo <= 0.0 <= hi else 0.5 * (lo + hi))



def all_fixed_message(source: str, log: str = "LOG.mcap") -> str:
    """Why a calibration with every parameter fixed by the config ``source`` (bounds
    min = max) does not run, and what builds the map with those values instead."""
    return (
        f"Could not use config {source}: every parameter is fixed (min = max), so there is "
        "nothing to calibrate; to build the map and its I(m) with these values, write them "
        f"as a calibration.json (floors, lasers) and run floorcal evaluate {log} --params "
        "THAT.json --out DIR"
    )


@dataclass(frozen=True)
class CalibrationSettings:
    """How a calibration runs. ``PRESETS`` holds the paper's and the default's values."""

    resolution: float = 0.025  # m per grid cell
    scan_step: int = 100  # use every n-th scan of each laser
    projection: str = "virtual"  # "virtual": one 360-degree scan at the robot origin; "rays"
    median_window: int = 3  # beams, odd; 1 = off
    segment_jump: float = 0.1  # m; neighbouring beams further apart start a new segment
    virtual_beams: int = 1024  # beams over 360 degrees of the virtual scan
    objective: str = "map_information"  # or "crispness", "thinness"; "auto": chosen by measurement
    crisp_resolution: float = 0.01  # m, cell of the crispness splat grid
    thin_resolution: float = 0.2  # m, cell of the thinness moment grid (one wall's line each)
    window_turn: float = 0.0  # rad of turning per window of the crispness; 0 = whole drive
    swarm_size: int = 40
    informants: int = 3
    generations: int = 40  # swarm evaluations, the initial one included
    asynchronous: bool = True  # SPSO-2011 as the reference (particles move one by one)
    restarts: int = 1  # independent swarms (their spread joins the reported uncertainty);
    # 0: one for crispness, three for thinness (floorcal.calib.engine.AUTO_RESTARTS)
    refine_evaluations: int = 0  # CMA-ES evaluations after the swarm; 0 = none (paper)
    # generations, refine_ and spread_evaluations are for this many searched parameters, (D / N)^2
    # times as many for D > N (CalibrationSettings.for_parameters); 0: as given (paper)
    budget_parameters: int = 0
    refine_scan_step: int = 10  # scans of the refinement stage: every n-th
    search_scans: int = 0  # at least this many scans per laser in the search (0: scan_step)
    refine_scans: int = 0  # at least this many per laser in the refinement (0: its step)
    search_max_scans: int = 0  # at most this many scans of any laser in the search (0: any)
    refine_max_scans: int = 0  # at most this many of any laser in the refinement (0: any)
    refine_min_scan_step: int = 1  # refinement: every n-th scan at the most often (a short log)
    refine_sigma: float = 0.05  # CMA-ES initial step, as a fraction of each bound range
    spread_evaluations: int = 0  # per half-sample of the jackknife spread (refinement only)
    spread_blocks: int = 8  # stretches of the drive the jackknife's half-samples are of
    scan_offset: int = 0  # first scan used (every scan_step-th from here)
    beam_step: int = 1  # use every n-th beam of each scan
    min_floor_run_s: float = 0.0  # /floor/class runs shorter than this join the floor before
    # Look for the time offset of every laser whose config gives none over +-this many
    # seconds before the search (floorcal.calib.time_offsets); 0: use the stamps as they are.
    time_offset_scan: float = 0.0
    seed: int = 0
    threads: int = 0  # 0: all cores

    def for_parameters(self, parameters: int) -> CalibrationSettings:
        """These settings for ``parameters`` searched parameters: with ``budget_parameters``
        N > 0, the swarm's ``generations``, ``refine_evaluations`` and
        ``spread_evaluations`` are for up to N and (D / N)^2 times as many beyond (the
        swarm and CMA-ES learn a D-dimensional peak: on a three-floor corridor drive's 17
        parameters the budgets of 12 stopped in another basin, 0.3 % off in the radii;
        docs/calibration.md)."""
        n = self.budget_parameters
        if n <= 0 or parameters <= n:
            return self
        scale = (parameters / n) ** 2
        return replace(self, generations=int(round(self.generations * scale)),
                       refine_evaluations=int(round(self.refine_evaluations * scale)),
                       spread_evaluations=int(round(self.spread_evaluations * scale)))

    @property
    def jackknife(self) -> bool:
        """Whether the spread has the block jackknife: refinement, and a budget for it."""
        return self.refine_evaluations > 0 and self.spread_evaluations > 0

    def check(self, where: str) -> None:
        def bad(key: str, why: str) -> ConfigError:
            return ConfigError(f"Could not use config {where}: calibration.{key} {why}")

        if not (math.isfinite(self.resolution) and 0.001 <= self.resolution <= 1.0):
            raise bad("resolution", f"= {self.resolution} must be between 0.001 and 1 m")
        for key in (
            "scan_step",
            "beam_step",
            "swarm_size",
            "informants",
            "generations",
            "virtual_beams",
            "refine_scan_step",
            "refine_min_scan_step",
        ):
            if getattr(self, key) < 1:
                raise bad(key, "must be 1 or more")
        if self.restarts < 0:
            raise bad("restarts", "must be 0 (one for crispness, three for thinness) or more")
        if self.spread_blocks < 2 or self.spread_blocks & (self.spread_blocks - 1):
            raise bad("spread_blocks", f"= {self.spread_blocks} must be a power of 2 (2, 4, 8, "
                      "16, ...): the jackknife's half-samples are balanced by a Hadamard matrix")
        if self.swarm_size < 2:
            raise bad("swarm_size", "must be 2 or more")
        if self.median_window < 1 or self.median_window % 2 == 0:
            raise bad("median_window", f"= {self.median_window} must be odd and positive")
        if not self.segment_jump > 0:
            raise bad("segment_jump", "must be positive")
        if self.projection not in ("virtual", "rays"):
            raise bad("projection", f"= {self.projection!r} must be 'virtual' or 'rays'")
        if self.objective not in (*OBJECTIVES, AUTO):
            raise bad("objective", f"= {self.objective!r} must be one of "
                      + ", ".join(map(repr, (*OBJECTIVES, AUTO))))  # fmt: skip
        if not (math.isfinite(self.crisp_resolution) and 0.001 <= self.crisp_resolution <= 0.1):
            raise bad("crisp_resolution", "must be between 0.001 and 0.1 m")
        if not (math.isfinite(self.thin_resolution) and 0.02 <= self.thin_resolution <= 1.0):
            raise bad("thin_resolution", "must be between 0.02 and 1 m")
        if self.search_scans < 0 or self.refine_scans < 0:
            raise bad("search_scans", "and refine_scans must be 0 (no minimum) or more")
        for key in ("search_max_scans", "refine_max_scans"):
            if getattr(self, key) < 0:
                raise bad(key, "must be 0 (no maximum) or more")
        if self.budget_parameters < 0:
            raise bad("budget_parameters", "must be 0 (budgets as given) or more")
        if self.refine_evaluations < 0 or self.spread_evaluations < 0 or self.scan_offset < 0:
            raise bad("refine_evaluations", "and spread_evaluations, scan_offset must be >= 0")
        if not (math.isfinite(self.window_turn) and self.window_turn >= 0):
            raise bad("window_turn", "must be 0 (the whole drive) or more radians")
        if not 0 < self.refine_sigma <= 1:
            raise bad("refine_sigma", "must be in (0, 1]")
        if not (math.isfinite(self.min_floor_run_s) and self.min_floor_run_s >= 0):
            raise bad("min_floor_run_s", "must be 0 or more seconds")
        if not (math.isfinite(self.time_offset_scan) and 0 <= self.time_offset_scan <= 2.0):
            raise bad("time_offset_scan", "must be between 0 (off) and 2 s")
        if self.threads < 0:
            raise bad("threads", "must be 0 (all cores) or more")
        if self.seed < 0:
            raise bad("seed", "must be 0 or more")


PRESETS: dict[str, CalibrationSettings] = {
    # The paper's settings: every 100th scan, 40 particles x 40 generations of
    # SPSO-2011 (asynchronous, as the reference), virtual-scan projection, I(m)
    # as the fitness, no refinement.
    "paper": CalibrationSettings(),
    # Measured best (docs/calibration.md): each laser's time offset looked for over
    # +-0.3 s (three periods of a 10 Hz laser), the swarm over every 40th scan (80-160 a
    # laser), CMA-ES refinement over every 10th (350-700 a laser, never more often than
    # every 2nd), every 2nd beam, the balanced half-sample jackknife's spread, budgets
    # for 12 parameters scaled beyond; all of it with crispness, then with thinness (three
    # restarts) when crispness's result shows the contraction's mark, keeping the one
    # the drive's evidence prefers.
    "default": CalibrationSettings(
        objective=AUTO,
        restarts=0,
        projection="rays",
        scan_step=40,
        beam_step=2,
        asynchronous=False,
        refine_evaluations=3000,
        budget_parameters=12,
        refine_scan_step=10,
        refine_sigma=0.02,
        spread_evaluations=150,
        min_floor_run_s=2.0,
        time_offset_scan=0.3,
        window_turn=5.0,
        search_scans=80,
        refine_scans=350,
        search_max_scans=160,
        refine_max_scans=700,
        refine_min_scan_step=2,
    ),
}
DEFAULT_PRESET = "default"


def _bounds(where: str, key: str, value: Any) -> Bounds:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise ConfigError(f"Could not use config {where}: {key} must be [min, max], got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"Could not use config {where}: {key} bounds must be finite")
    if lo > hi:
        raise ConfigError(f"Could not use config {where}: {key} has min {lo:g} > max {hi:g}")
    return lo, hi


def _mapping(where: str, key: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"Could not use config {where}: {key} must be a mapping")
    return value


def _known_keys(where: str, data: dict[str, Any], valid: Iterable[str], section: str) -> None:
    """Refuse the first key of ``data`` that is not in ``valid``, naming the nearest one."""
    message = first_unknown(data, valid, section)
    if message:
        raise ConfigError(f"Could not use config {where}: {message}")


SETTING_NAMES = tuple(f.name for f in fields(CalibrationSettings))


def parse_robot_config(data: Any, where: str) -> RobotConfig:
    """Check and convert a robot config already loaded from YAML.

    Unknown keys are checked before missing ones, so that a typo
    (``left_raduis``) is reported as itself, with the key it was meant to be.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"Could not use config {where}: the top level must be a mapping")
    _known_keys(where, data, SECTIONS, "")
    odo_raw = _mapping(where, "odometry", data.get("odometry"))
    _known_keys(where, odo_raw, WHEEL_KEYS, "odometry")
    missing = [k for k in WHEEL_KEYS if k not in odo_raw]
    if missing:
        raise ConfigError(f"Could not use config {where}: odometry lacks {', '.join(missing)}")
    odometry = {k: _bounds(where, f"odometry.{k}", odo_raw[k]) for k in WHEEL_KEYS}
    floors: dict[str, dict[str, Bounds]] = {}
    for name, override in _mapping(where, "floors", data.get("floors")).items():
        override = _mapping(where, f"floors.{name}", override)
        _known_keys(where, override, WHEEL_KEYS, f"floors.{name}")
        floors[str(name)] = {
            k: _bounds(where, f"floors.{name}.{k}", v) for k, v in override.items()
        }
    lasers: dict[str, dict[str, Bounds]] = {}
    laser_raw = _mapping(where, "lasers", data.get("lasers"))
    if not laser_raw:
        raise ConfigError(f"Could not use config {where}: no lasers given")
    for name, pose in laser_raw.items():
        pose = _mapping(where, f"lasers.{name}", pose)
        _known_keys(where, pose, LASER_KEYS + LASER_OPTIONAL_KEYS, f"lasers.{name}")
        missing = [k for k in LASER_KEYS if k not in pose]
        if missing:
            raise ConfigError(
                f"Could not use config {where}: lasers.{name} lacks {', '.join(missing)}"
            )
        lasers[str(name)] = {k: _bounds(where, f"lasers.{name}.{k}", v) for k, v in pose.items()}
    calibration = _mapping(where, "calibration", data.get("calibration"))
    _known_keys(where, calibration, SETTING_NAMES, "calibration")
    nominal = _nominal(where, _mapping(where, "nominal", data.get("nominal")))
    return RobotConfig(odometry, floors, lasers, dict(calibration), where, nominal)


def _value(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"Could not use config {where}: {key} must be a number, got {value!r}")
    return float(value)


def _nominal(where: str, data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The ``nominal:`` section: ``odometry`` and ``floors.NAME`` with wheel keys,
    ``lasers.NAME`` with laser keys, one number each; any of them may be left out."""
    _known_keys(where, data, ("odometry", "floors", "lasers"), "nominal")
    odometry = _mapping(where, "nominal.odometry", data.get("odometry"))
    _known_keys(where, odometry, WHEEL_KEYS, "nominal.odometry")
    out: dict[str, dict[str, Any]] = {
        "odometry": {k: _value(where, f"nominal.odometry.{k}", v) for k, v in odometry.items()},
        "floors": {},
        "lasers": {},
    }
    for section, keys in (("floors", WHEEL_KEYS), ("lasers", LASER_KEYS + LASER_OPTIONAL_KEYS)):
        for name, entry in _mapping(where, f"nominal.{section}", data.get(section)).items():
            entry = _mapping(where, f"nominal.{section}.{name}", entry)
            _known_keys(where, entry, keys, f"nominal.{section}.{name}")
            out[section][str(name)] = {
                k: _value(where, f"nominal.{section}.{name}.{k}", v) for k, v in entry.items()
            }
    return out


DEFAULT_CONFIG = "default_robot"
"""The built-in config used without ``--config``."""


def _built_in_files() -> dict[str, Any]:
    """The robot configs the package ships (``floorcal/data/*.yaml``), by name (the file's
    name without ``.yaml``)."""
    data = resources.files("floorcal.data")
    found = {entry.name.removesuffix(".yaml"): entry for entry in data.iterdir()
             if entry.name.endswith(".yaml") and entry.is_file()}  # fmt: skip
    return dict(sorted(found.items()))


def built_in_configs() -> dict[str, str]:
    """Every built-in robot config's name and what it is: the first line of its header
    comment (the default's marked as such)."""
    out = {}
    for name, entry in _built_in_files().items():
        lines = entry.read_text(encoding="utf-8").splitlines()
        first = next((line.lstrip("#").strip() for line in lines if line.startswith("#")), "")
        first = first.rstrip(".")
        out[name] = f"{first}; the default, without --config" if name == DEFAULT_CONFIG else first
    return out


def built_in_name(given: str | Path) -> str | None:
    """The built-in config ``given`` names (``NAME`` or ``NAME.yaml``) when no file of that
    path exists (a path that exists wins), else None."""
    text = str(given)
    if Path(text).exists():
        return None
    name = text.removesuffix(".yaml")
    return name if name in _built_in_files() else None


def load_robot_config(path: str | Path | None) -> RobotConfig:
    """Read a robot YAML, or a built-in config by its name (:func:`built_in_configs`) when
    no file of that path exists; ``None`` gives the built-in default robot. A path that
    neither exists nor names a built-in config is an error naming the built-in ones."""
    if path is None:
        text = _built_in_files()[DEFAULT_CONFIG].read_text(encoding="utf-8")
        return parse_robot_config(yaml.safe_load(text), "built-in default robot")
    name = built_in_name(path)
    if name is not None:
        text = _built_in_files()[name].read_text(encoding="utf-8")
        return parse_robot_config(yaml.safe_load(text), f"built-in config {name}")
    if not Path(path).exists():
        raise ConfigError(
            f"{path}: cannot read robot config: no such file, nor the name of a built-in "
            f"config ({', '.join(_built_in_files())}; floorcal calibrate --list-configs)"
        )
    return parse_robot_config(read_yaml(path, ConfigError, "robot config"), str(path))


_KIND = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}


def _setting_value(current: Any, value: Any) -> Any:
    """``value`` as the type of the setting's ``current`` value; TypeError or ValueError if not.

    Booleans must be true or false; an integer setting takes a whole number
    (``40`` or ``40.0``, not ``2.5`` or ``true``); a real one any number, or a
    string such as ``1e-2`` (which YAML reads as a string); a string setting a string.
    """
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise TypeError
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError
        if not float(value).is_integer():
            raise ValueError
        return int(value)
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise TypeError
        return float(value)
    if not isinstance(value, str):
        raise TypeError
    return value


def settings_for(
    preset: str, config: RobotConfig, overrides: dict[str, Any] | None = None
) -> CalibrationSettings:
    """The preset's settings, then the config's ``calibration`` section, then ``overrides``.

    ``overrides`` are the command line's (``--set KEY=VALUE``, ``--seed``, ``--threads``).
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    settings = PRESETS[preset]
    for source, values in ((config.source, config.calibration), ("command line", overrides or {})):
        for key, value in values.items():
            if value is None:
                continue
            if key not in SETTING_NAMES:
                raise ConfigError(
                    f"Could not use config {source}: unknown setting calibration.{key} "
                    f"{suggestion(key, SETTING_NAMES)}"
                )
            current = getattr(settings, key)
            try:
                converted = _setting_value(current, value)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"Could not use config {source}: calibration.{key} = {value!r} is not "
                    f"{_KIND[type(current)]}"
                ) from None
            settings = replace(settings, **{key: converted})
        settings.check(source)
    return settings
