"""Laser scan pre-processing: validity, median filter, segmentation (docs/method.md: scans).

The filters take the (M, B) range array of one laser and return arrays of the
same shape. A beam is valid when its range is finite and inside
[range_min, range_max]; invalid beams never become valid here.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _median_rows(values: np.ndarray, valid: np.ndarray, half: int, out: np.ndarray) -> None:
    """The median of every valid beam over the valid beams within ``half`` of it."""
    rows, beams = values.shape
    window = np.empty(2 * half + 1)
    for m in range(rows):
        for b in range(beams):
            if not valid[m, b]:
                out[m, b] = np.nan
                continue
            n = 0
            for k in range(max(0, b - half), min(beams, b + half + 1)):
                if valid[m, k]:
                    v = values[m, k]
                    i = n  # insertion sort: the window holds a few beams
                    while i > 0 and window[i - 1] > v:
                        window[i] = window[i - 1]
                        i -= 1
                    window[i] = v
                    n += 1
            mid = n // 2
            out[m, b] = window[mid] if n % 2 else (window[mid - 1] + window[mid]) / 2.0


def median_filter(ranges: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Median of each valid beam over its ``window`` neighbours in the same scan.

    Invalid neighbours are left out of the median (so a dropout next to a wall
    does not drag the wall in); the scan's ends use the neighbours they have.
    With an even number of valid neighbours it is the mean of the middle two.
    """
    values = np.where(valid, ranges, np.nan).astype(np.float64)
    if window <= 1:
        return values
    out = np.empty_like(values)
    _median_rows(values, np.ascontiguousarray(valid, dtype=np.bool_), window // 2, out)
    return out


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
