"""Plane geometry of the simulated worlds, shared by the world's checks and the colour
sensor's footprint."""

from __future__ import annotations

import numpy as np


def distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance (m) from each of (N, 2) points to the nearest of (M, 4) segments."""
    a = segments[:, :2]
    edge = segments[:, 2:] - a
    length_sq = np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-300)
    result = np.empty(len(points))
    chunk = max(1, 2_000_000 // max(len(segments), 1))
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None, :]
        along = np.clip(np.einsum("nmk,mk->nm", p - a, edge) / length_sq, 0.0, 1.0)
        nearest = a + along[..., None] * edge
        result[start : start + chunk] = np.sqrt(((p - nearest) ** 2).sum(axis=-1)).min(axis=1)
    return result
