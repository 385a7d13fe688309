"""Times of session logs: float seconds <-> ``builtin_interfaces/Time`` and nanoseconds.

The one conversion floorcal's readers and writers use (docs/log_format.md,
"Time"), so that a stamp written and read back, and a stamp and the MCAP log
time made from it, agree. Seconds go to nanoseconds as the integer nearest the
float64 product ``seconds * 1e9``, ties to even (Python's ``round``); back by
multiplying by ``1e-9``. The two are not exact inverses: at present-day Unix
times float64 seconds resolve ~0.24 us.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def seconds_to_ns(seconds: float) -> int:
    """``seconds`` as integer nanoseconds (the nearest to ``seconds * 1e9``, ties to even)."""
    # float() first: a numpy float32 would otherwise multiply in float32.
    return round(float(seconds) * 1e9)


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds as float seconds."""
    return ns * 1e-9


def seconds_to_stamp(seconds: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of ``seconds``, with ``0 <= nanosec < 1e9`` (a time before
    the epoch has a negative ``sec``, as ``builtin_interfaces/Time`` has it)."""
    return divmod(seconds_to_ns(seconds), NS_PER_S)


def stamp_to_seconds(sec: int, nanosec: int) -> float:
    """Float seconds of a ``builtin_interfaces/Time``."""
    return float(sec) + float(nanosec) * 1e-9
