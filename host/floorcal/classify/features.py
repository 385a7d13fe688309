"""Feature definitions of the floor classifier, by name.

A feature vector is computed from the **median-filtered, down-sampled**
TCS230 channels of one output index (filter each raw channel first, then
form the feature; docs/classifier_preprocessing.md), columns
``(red, green, blue, clear)`` in Hz. All arithmetic is float32, as on the
firmware (avr-gcc's ``float``):

``rgb``
    red, green, blue: the paper's features (Pei & Kleeman 2015).
``rgbc``
    red, green, blue, clear.
``rgb/clear``
    red/c, green/c, blue/c with ``c = max(clear, 1 Hz)``: brightness-normalised,
    so a common factor (LED brightness, mounting height) cancels.
``chromaticity``
    red/s, green/s, blue/s with ``s = max(red + green + blue, 1 Hz)``.
``rgb/clear+clear``
    red/c, green/c, blue/c, clear: the normalised colour plus the brightness.
``rgb/clear+logclear``
    red/c, green/c, blue/c, ln(c / 1 Hz): the same with the brightness on a log
    scale, so a change of LED brightness or height shifts it by the same amount
    on every floor.

The name is what the model records (ONNX metadata ``floorcal.features``) and
what the firmware header carries. docs/classifier.md has the measurement that
chose the default, :data:`DEFAULT_FEATURES`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

import numpy as np

from floorcal.errors import FloorcalError

CHANNELS: Final[tuple[str, ...]] = ("red", "green", "blue", "clear")
"""Column order of the filtered samples every feature is computed from."""

MIN_DENOMINATOR_HZ: Final[float] = 1.0
"""A normalising sum or clear value below this is taken as this (no division by 0)."""

DEFAULT_FEATURES: Final[str] = "rgb/clear+clear"
"""The measured best across lighting and height changes (docs/classifier.md)."""


class FeatureError(FloorcalError):
    """An unknown feature definition, or samples it cannot be computed from."""


def _rgb(x: np.ndarray) -> np.ndarray:
    return x[:, :3]


def _rgbc(x: np.ndarray) -> np.ndarray:
    return x[:, :4]


def _clear(x: np.ndarray) -> np.ndarray:
    return np.maximum(x[:, 3:4], np.float32(MIN_DENOMINATOR_HZ))


def _rgb_over_clear(x: np.ndarray) -> np.ndarray:
    return x[:, :3] / _clear(x)


def _chromaticity(x: np.ndarray) -> np.ndarray:
    total = np.maximum(x[:, :3].sum(axis=1, keepdims=True), np.float32(MIN_DENOMINATOR_HZ))
    return x[:, :3] / total


def _rgb_over_clear_and_clear(x: np.ndarray) -> np.ndarray:
    return np.concatenate([_rgb_over_clear(x), x[:, 3:4]], axis=1)


def _rgb_over_clear_and_log_clear(x: np.ndarray) -> np.ndarray:
    return np.concatenate([_rgb_over_clear(x), np.log(_clear(x))], axis=1)


_DEFINITIONS: Final[dict[str, tuple[tuple[str, ...], Callable[[np.ndarray], np.ndarray]]]] = {
    "rgb": (("red", "green", "blue"), _rgb),
    "rgbc": (("red", "green", "blue", "clear"), _rgbc),
    "rgb/clear": (("red/clear", "green/clear", "blue/clear"), _rgb_over_clear),
    "chromaticity": (("red/sum", "green/sum", "blue/sum"), _chromaticity),
    "rgb/clear+clear": (
        ("red/clear", "green/clear", "blue/clear", "clear"),
        _rgb_over_clear_and_clear,
    ),
    "rgb/clear+logclear": (
        ("red/clear", "green/clear", "blue/clear", "ln(clear)"),
        _rgb_over_clear_and_log_clear,
    ),
}

FEATURE_SETS: Final[tuple[str, ...]] = tuple(_DEFINITIONS)
"""Every known feature definition."""


def check_name(name: str) -> str:
    """``name`` if it is a known feature definition, else :class:`FeatureError`."""
    if not isinstance(name, str) or name not in _DEFINITIONS:
        raise FeatureError(
            f"unknown feature definition {name!r} (known: {', '.join(FEATURE_SETS)})"
        )
    return name


def feature_columns(name: str) -> tuple[str, ...]:
    """Names of the feature columns of definition ``name``, in model input order."""
    return _DEFINITIONS[check_name(name)][0]


def feature_count(name: str) -> int:
    """Number of features (model inputs) of definition ``name``."""
    return len(feature_columns(name))


def features(rgbc_filtered: np.ndarray, name: str) -> np.ndarray:
    """Feature vectors ``(n, d)`` float32 from filtered ``(n, 4)`` red, green, blue, clear (Hz)."""
    columns, compute = _DEFINITIONS[check_name(name)]
    x = np.asarray(rgbc_filtered)
    if x.ndim != 2 or x.shape[1] != len(CHANNELS):
        raise FeatureError(
            f"features need an (n, 4) array of red, green, blue, clear; got shape {x.shape}"
        )
    if x.dtype.kind not in "iuf":
        raise FeatureError(f"features need numeric samples, got dtype {x.dtype}")
    x = x.astype(np.float32, copy=False)
    if not np.isfinite(x).all():
        raise FeatureError("samples contain NaN or infinity")
    out = np.ascontiguousarray(compute(x), dtype=np.float32)
    assert out.shape == (len(x), len(columns))
    return out
