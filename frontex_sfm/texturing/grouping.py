"""Grouping rows by a small non-negative integer key, shared by the levelling (rows of the pair
equations, entries of each photo) the super-faces (candidate photos of patches) and the colour
samples (entries of each photo)."""

from __future__ import annotations

from typing import Callable

import numpy as np


def group_keys(key: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for int keys in [0, size): the sorted distinct
    keys (G,) and the group of every row (N,). By a table over all keys (no sort) when ``size``
    is not much more than the number of rows."""
    key = np.asarray(key, dtype=np.int64)
    if size <= 4 * len(key) + 1024:
        present = np.bincount(key, minlength=size) > 0
        return np.flatnonzero(present), (np.cumsum(present) - 1)[key]
    # np.unique's values by a sort (numpy 2's hash-based unique of integers is many times slower).
    order = np.argsort(key)  # (any order of equal keys gives the same groups)
    ordered = key[order]
    new = np.empty(len(key), dtype=bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    inverse = np.empty(len(key), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ordered[new], inverse


def unique_sorted(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)`` for an int array, by a sort (see :func:`group_keys`)."""
    ordered = np.sort(values)
    keep = np.empty(len(ordered), dtype=bool)
    keep[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return ordered[keep]


FEW_VALUES = 32  # up to this many values, a pass per value; more, one sort up front


def entries_of(values: np.ndarray, n: int) -> Callable[[int], np.ndarray]:
    """For int values (N,) in [-1, n): the function v -> sorted indices where ``values == v``.
    For few values a comparison per call (calls on threads run in parallel), for many one stable
    sort up front (a radix sort for 16-bit keys); both give the same indices."""
    if n <= FEW_VALUES:
        return lambda v: np.flatnonzero(values == v)
    order, bounds = sorted_entries(values, n)
    return lambda v: order[bounds[v]:bounds[v + 1]]


def sorted_entries(values: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For int values (N,) in [-1, n): ``order`` (N,), the indices sorted by value (stable, so
    each value's indices ascending), and ``bounds`` (n + 1,), so the indices of value v are
    ``order[bounds[v]:bounds[v + 1]]``. A radix sort for 16-bit keys."""
    key = values.astype(np.int16) if n < 2**15 else values
    order = np.argsort(key, kind="stable")
    bounds = np.searchsorted(key[order], np.arange(n + 1))
    return order, bounds
