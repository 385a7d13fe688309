"""The session file: which devices a recording reads, on which ports (docs/recording.md).

Keys, defaults and an example: docs/recording.md. Unknown keys are refused with the
nearest valid one.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

from floorcal.atomic import replacing
from floorcal.device.protocol import LED_MODES, SCALING_CODES
from floorcal.errors import FloorcalError
from floorcal.yaml_file import first_unknown, read_yaml, unknown

KINDS: Final[tuple[str, ...]] = ("urg04lx", "pioneer", "colour_board")
DEFAULT_BAUD: Final[dict[str, int]] = {"urg04lx": 115200, "pioneer": 9600, "colour_board": 115200}
LED_MODE_NAMES: Final[tuple[str, ...]] = tuple(LED_MODES)  # the protocol's, the default first

_COMMON = ("kind", "port", "baud")
_KEYS: Final[dict[str, tuple[str, ...]]] = {
    "urg04lx": _COMMON,
    "pioneer": (*_COMMON, "ticks_per_rev", "left_sign", "right_sign"),
    "colour_board": (*_COMMON, "leds", "gate_us", "scaling"),
}
_TOP = ("devices", "info", "simulation")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class SessionFileError(FloorcalError):
    """A session file that cannot be used; the message names the file and the fault."""


@dataclass(frozen=True)
class DeviceSpec:
    """One device of the session file."""

    name: str
    kind: str
    port: str
    baud: int
    ticks_per_rev: int | None = None  # None: the driver's Pioneer 2-DX figure
    left_sign: int = 1
    right_sign: int = 1
    leds: str = "on"
    gate_us: int | None = None
    scaling: int = 100

    @property
    def topic(self) -> str:
        """The laser's LaserScan topic."""
        return f"/{self.name}/scan"

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "port": self.port, "baud": self.baud}
        if self.kind == "pioneer":
            if self.ticks_per_rev is not None:
                out["ticks_per_rev"] = self.ticks_per_rev
            out.update(left_sign=self.left_sign, right_sign=self.right_sign)
        elif self.kind == "colour_board":
            out.update(leds=self.leds, scaling=self.scaling)
            if self.gate_us is not None:
                out["gate_us"] = self.gate_us
        return out


@dataclass
class SessionFile:
    devices: dict[str, DeviceSpec]
    info: dict[str, Any] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    """Written by ``floorcal sim-devices``: what is simulated and when it started."""
    source: str = "<session>"

    def of_kind(self, kind: str) -> list[DeviceSpec]:
        return [d for d in self.devices.values() if d.kind == kind]

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"devices": {n: d.as_dict() for n, d in self.devices.items()}}
        if self.info:
            out["info"] = dict(self.info)
        if self.simulation:
            out["simulation"] = dict(self.simulation)
        return out

    def write(self, path: str | Path) -> None:
        """Write the file atomically (readers never see half of it)."""
        text = yaml.safe_dump(self.as_dict(), sort_keys=False)
        with replacing(Path(path)) as stream:
            stream.write(text.encode())


def _int(value: Any, where: str, low: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SessionFileError(f"{where} must be a whole number, got {value!r}")
    if low is not None and value < low:
        raise SessionFileError(f"{where} must be {low} or more, got {value}")
    return value


def _device(name: str, data: Any) -> DeviceSpec:
    where = f"devices.{name}"
    if not _NAME.match(name):
        raise SessionFileError(f"device name '{name}' is not a ROS name (letters, digits, _)")
    if not isinstance(data, dict):
        raise SessionFileError(f"{where} must be a mapping")
    kind = data.get("kind")
    if kind is None:
        raise SessionFileError(f"{where}: no kind (one of {', '.join(KINDS)})")
    if kind not in KINDS:
        raise SessionFileError(f"{where}.kind: {unknown(str(kind), KINDS, 'device kind')}")
    message = first_unknown(data, _KEYS[kind], where)
    if message:
        raise SessionFileError(message)
    port = data.get("port")
    if not isinstance(port, str) or not port:
        raise SessionFileError(f"{where}.port must be a serial port path")
    baud = _int(data.get("baud", DEFAULT_BAUD[kind]), f"{where}.baud", 300)
    extra: dict[str, Any] = {}
    if kind == "pioneer":
        if data.get("ticks_per_rev") is not None:
            extra["ticks_per_rev"] = _int(data["ticks_per_rev"], f"{where}.ticks_per_rev", 1)
        for key in ("left_sign", "right_sign"):
            sign = _int(data.get(key, 1), f"{where}.{key}")
            if sign not in (-1, 1):
                raise SessionFileError(f"{where}.{key} must be 1 or -1, got {sign}")
            extra[key] = sign
    elif kind == "colour_board":
        leds = data.get("leds", "on")
        if leds not in LED_MODE_NAMES:
            raise SessionFileError(
                f"{where}.leds: {unknown(str(leds), LED_MODE_NAMES, 'LED mode')}"
            )
        extra["leds"] = leds
        if data.get("gate_us") is not None:
            extra["gate_us"] = _int(data["gate_us"], f"{where}.gate_us", 1)
        scaling = _int(data.get("scaling", 100), f"{where}.scaling")
        if scaling not in SCALING_CODES:
            percents = sorted(SCALING_CODES)
            raise SessionFileError(
                f"{where}.scaling must be {', '.join(map(str, percents[:-1]))} or "
                f"{percents[-1]} (per cent), got {scaling}"
            )
        extra["scaling"] = scaling
    return DeviceSpec(name, kind, port, baud, **extra)


def parse_session(data: Any, source: str = "<session>") -> SessionFile:
    try:
        if not isinstance(data, dict):
            raise SessionFileError("must be a mapping with a devices: section")
        message = first_unknown(data, _TOP)
        if message:
            raise SessionFileError(message)
        devices = data.get("devices")
        if not isinstance(devices, dict) or not devices:
            raise SessionFileError("devices: must name at least one device")
        specs = {str(name): _device(str(name), value) for name, value in devices.items()}
        if len(specs_of(specs, "pioneer")) > 1:
            raise SessionFileError("more than one pioneer device: a log holds one /wheels")
        if len(specs_of(specs, "colour_board")) > 1:
            raise SessionFileError("more than one colour_board: a log holds one /floor/colour")
        ports = [s.port for s in specs.values()]
        for port in ports:
            if ports.count(port) > 1:
                raise SessionFileError(f"port {port} is named for two devices")
        info = data.get("info") or {}
        if not isinstance(info, dict):
            raise SessionFileError("info: must be a mapping of names to values")
        for key, value in info.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise SessionFileError(f"info.{key} must be finite")
        simulation = data.get("simulation") or {}
        if not isinstance(simulation, dict):
            raise SessionFileError("simulation: must be a mapping")
    except SessionFileError as err:
        raise SessionFileError(f"{source}: {err}") from None
    return SessionFile(specs, {str(k): v for k, v in info.items()}, dict(simulation), source)


def specs_of(specs: dict[str, DeviceSpec], kind: str) -> list[DeviceSpec]:
    return [s for s in specs.values() if s.kind == kind]


def load_session(path: str | Path) -> SessionFile:
    path = Path(path)
    return parse_session(read_yaml(path, SessionFileError, "session file"), str(path))
