"""Planar vector helpers for the hot paths."""

from __future__ import annotations

import numpy as np

__all__ = ["norm2", "sum_by_index"]


def norm2(v: np.ndarray) -> np.ndarray:
    """Euclidean length of 2-D vectors over the last axis, ``(..., 2) -> (...)``.

    ``sqrt(x^2 + y^2)``: about nine times faster than ``np.linalg.norm(v, axis=-1)`` on
    (10000, 5, 5, 2) (measured 1.4 ms against 12.4 ms); fine for coordinates below 1e150.
    """
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def sum_by_index(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """Row sums ``(size, 2)`` of vectors ``values`` ``(P, 2)`` grouped by ``index`` ``(P,)``,
    added in the order given (``np.bincount`` per component)."""
    return np.stack([np.bincount(index, values[:, c], minlength=size) for c in range(2)], axis=-1)
