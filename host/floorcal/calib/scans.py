"""Laser scan pre-processing: validity, median filter, segmentation (docs/method.md: scans).

The filters take the (M, B) range array of one laser and return arrays of the
same shape. A beam is valid when its range is finite and inside
[range_min, range_max]; invalid beams never become valid here.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def median_filter(ranges: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Median of each valid beam over its ``window`` neighbours in the same scan.

    Invalid neighbours are left out of the median (so a dropout next to a wall
    does not drag the wall in); the scan's ends use the neighbours they have.
    """
    if window <= 1:
        return np.where(valid, ranges, np.nan).astype(np.float64)
    half = window // 2
    values = np.where(valid, ranges, np.nan).astype(np.float64)
    padded = np.pad(values, ((0, 0), (half, half)), constant_values=np.nan)
    windows = sliding_window_view(padded, window, axis=1)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(windows, axis=2)
    return np.where(valid, med, np.nan)


def segment_ids(ranges: np.ndarray, jump: float) -> np.ndarray:
    """Segment number of every beam (-1 for invalid), restarting per scan.

    A segment is a run of valid neighbouring beams whose ranges differ by at
    most ``jump`` metres; a gap or a larger jump starts a new one. The virtual
    scan interpolates only between beams of one segment, so the free space
    between a near and a far object is never filled in.
    """
    valid = np.isfinite(ranges)
    step = np.abs(np.diff(ranges, axis=1))
    with np.errstate(invalid="ignore"):
        joined = valid[:, 1:] & valid[:, :-1] & (step <= jump)
    starts = np.concatenate([valid[:, :1], valid[:, 1:] & ~joined], axis=1)
    ids = np.cumsum(starts, axis=1) - 1
    return np.where(valid, ids, -1)


def scan_period(stamps: np.ndarray, nominal: float) -> float:
    """A laser's median time between scans (s) from its stamps; ``nominal`` with one scan.

    The median, not the mean: dropped or repeated scans do not move it.
    """
    steps = np.diff(np.sort(stamps))
    return float(np.median(steps)) if len(steps) else nominal
