"""The drivers the recorder runs, one per session-file device kind.

``colour_board`` is :class:`ColourBoardDevice`, a :class:`~floorcal.device.readings.Device`
over :class:`floorcal.device.client.SensorBoard`; ``urg04lx`` is
:class:`floorcal.device.hokuyo.HokuyoUrg` and ``pioneer``
:class:`floorcal.device.p2os.PioneerP2os`, each on a serial port at the
session file's baud rate, built anew at every (re)open.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from floorcal.device.protocol import (
    Decision,
    Raw,
    Settings,
    cobs_encode,
    frame_bytes,
    settings_from_options,
)
from floorcal.device.readings import ColourReading, Device, FloorReading, Reading, Stamp
from floorcal.device.transport import BAUD, DeviceError
from floorcal.record.session_file import DeviceSpec

if TYPE_CHECKING:
    from floorcal.device.client import SensorBoard, StreamEvent

_RAW_WIRE_S = (len(cobs_encode(frame_bytes(Raw(0, 0.0, 0.0, 0.0, 0.0, 0), 0))) + 1) * 10 / BAUD
_DECISION_WIRE_S = (len(cobs_encode(frame_bytes(Decision(0, 0), 0))) + 1) * 10 / BAUD
POLL_S = 0.05
"""How long one poll of the colour board collects samples."""


class ColourBoardDevice:
    """The colour sensor board as a recorder device: RAW -> colour, DECISION -> floor class.

    Board times are passed on (``device_s``) with the frame's wire time as
    ``latency_s``; the recorder maps them. An unplug is an error here (no
    reopen): the recorder closes the device and opens it again, as for every kind.
    """

    def __init__(self, spec: DeviceSpec) -> None:
        self.name = spec.name
        self.spec = spec
        self.board: SensorBoard | None = None
        self._events: Iterator[StreamEvent] | None = None
        self.resets = 0

    @property
    def bad_frames(self) -> int:
        """Frames the client could not read (CRC, malformed, oversized, unknown)."""
        if self.board is None:
            return 0
        c = self.board.reader.counters
        return int(c.crc_errors + c.malformed + c.oversized + c.unknown)

    def _settings(self) -> Settings:
        return settings_from_options(self.spec.leds, self.spec.scaling, self.spec.gate_us)

    def open(self) -> None:
        from floorcal.device.client import SensorBoard
        from floorcal.device.transport import SerialTransport

        board = SensorBoard(SerialTransport(self.spec.port, self.spec.baud))
        try:
            board.handshake()
            board.configure(self._settings())
            board.start()
        except BaseException:
            board.close()
            raise
        self.board = board
        self._events = board.stream()

    def poll(self) -> list[Reading]:
        from floorcal.device.client import Reconnected

        if self._events is None:
            raise DeviceError(f"{self.name} is not open")
        out: list[Reading] = []
        end = time.monotonic() + POLL_S
        while time.monotonic() < end:
            event = next(self._events)
            if isinstance(event, Reconnected):
                self.resets += 1
                continue
            msg = event.message
            if isinstance(msg, Raw):
                stamp = Stamp(event.board_s, event.arrival_s, event.host_s, _RAW_WIRE_S)
                rgbc = (msg.red, msg.green, msg.blue, msg.clear)
                out.append(ColourReading(stamp, rgbc, bool(msg.flags & 1)))
            elif isinstance(msg, Decision):
                stamp = Stamp(event.board_s, event.arrival_s, event.host_s, _DECISION_WIRE_S)
                out.append(FloorReading(stamp, msg.class_id, event.label or str(msg.class_id)))
        return out

    def close(self) -> None:
        board, self.board, self._events = self.board, None, None
        if board is not None:
            board.close()


def make_device(spec: DeviceSpec) -> Device:
    """The driver for ``spec``'s kind, on a serial port at the file's baud rate."""
    if spec.kind == "colour_board":
        return ColourBoardDevice(spec)
    from floorcal.device.transport import SerialTransport

    if spec.kind == "urg04lx":
        from floorcal.device.hokuyo import HokuyoUrg

        return _OnOpen(spec, lambda: HokuyoUrg(SerialTransport(spec.port, spec.baud), spec.name))
    from floorcal.device.p2os import P2DX_TICKS_PER_REV, PioneerP2os

    ticks = spec.ticks_per_rev if spec.ticks_per_rev is not None else P2DX_TICKS_PER_REV
    return _OnOpen(
        spec,
        lambda: PioneerP2os(
            SerialTransport(spec.port, spec.baud),
            spec.name,
            ticks_per_rev=(ticks, ticks),
            sign=(spec.left_sign, spec.right_sign),
            baud=spec.baud,
        ),
    )


class _OnOpen:
    """A driver built (its port opened) in :meth:`open`, so a reconnect gets a new one."""

    def __init__(self, spec: DeviceSpec, build: Callable[[], Device]) -> None:
        self.name = spec.name
        self._build = build
        self.inner: Device | None = None

    @property
    def bad_frames(self) -> int:
        return int(getattr(self.inner, "bad_frames", 0) or 0)

    def open(self) -> None:
        self.inner = self._build()
        try:
            self.inner.open()
        except BaseException:
            self.close()
            raise

    def poll(self) -> list[Reading]:
        if self.inner is None:
            raise DeviceError(f"{self.name} is not open")
        return self.inner.poll()

    def close(self) -> None:
        inner, self.inner = self.inner, None
        if inner is not None:
            inner.close()
