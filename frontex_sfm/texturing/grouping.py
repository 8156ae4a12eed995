"""Grouping rows by a small non-negative integer key, shared by the levelling (rows of the pair
equations) and the super-faces (candidate photos of patches)."""

from __future__ import annotations

import numpy as np


def group_keys(key: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for int keys in [0, size): the sorted distinct
    keys (G,) and the group of every row (N,). By a table over all keys (no sort) when ``size``
    is not much more than the number of rows."""
    key = np.asarray(key, dtype=np.int64)
    if size <= 4 * len(key) + 1024:
        present = np.bincount(key, minlength=size) > 0
        return np.flatnonzero(present), (np.cumsum(present) - 1)[key]
    keys, inverse = np.unique(key, return_inverse=True)
    return keys, inverse.ravel()
