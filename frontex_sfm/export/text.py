"""Rows of numbers as text for the OBJ and VRML97 writers, at C speed, with the bytes of Python's
own formatting: ``repr(x)`` (the shortest text that reads back as the same float64), ``'%.9g' % x``
and ``'%d' % i``.

orjson turns a whole numpy array into text in C (shortest round-trip digits, as ``repr``; integers
as ``%d``), flattened: ``[a,b,c,d,...]``. Every K-th comma, found by numpy, becomes a row end in
place (a one-byte mark, ``]``, so nothing moves), then bytes.replace turns the commas and the
marks into the separators (a search for a three-byte ``],[`` between rows would cost 3-4 times
as much). Where orjson spells a
number differently from Python (exponents: ``1e-6`` for ``1e-06``, ``0.00001`` for ``1e-05``) the
row is formatted by Python instead; such rows are rare (coordinates below 1e-4 or from 1e16).
For ``%.9g`` the nine significant digits are found by numpy (``x * 10**k`` rounded to an integer
``N``, exact unless the product lies within 1e-6 of a rounding tie, where Python formats the
row), and ``N / 10**k`` (the float64 nearest to that decimal, one correctly rounded division) is
written by orjson, whose shortest digits are then exactly those nine, trailing zeros dropped.

Every function returns the rows as bytes: ``prefix``, the values separated by ``sep``, ``end``
(``\\n`` by default; a writer may turn it into its own line end with bytes.replace, as no
number holds one). The separators may hold anything but ``[`` and ``]``.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import Callable

import numpy as np
import orjson

_NUMPY = orjson.OPT_SERIALIZE_NUMPY
_POW10 = np.array([float(10 ** k) for k in range(23)])  # exact

# The OBJ and the VRML97 file of one model hold the same vertex and uv rows: made once, kept
# by a digest of the values (as export.images keeps encoded pages), up to this many bytes.
_SHARED_BYTES = 256 << 20
_shared: "OrderedDict[tuple, bytes]" = OrderedDict()
_shared_lock = threading.Lock()


def shared_rows(rows: Callable[[np.ndarray, bytes], bytes], values: np.ndarray, sep: bytes = b" ") -> bytes:
    """``rows(values, sep)``, reused when the same values were formatted the same way before."""
    v = np.ascontiguousarray(values)
    key = (rows.__name__, sep, v.dtype.str, v.shape, hashlib.blake2b(v.data, digest_size=20).digest())
    with _shared_lock:
        text = _shared.get(key)
        if text is not None:
            _shared.move_to_end(key)
            return text
    text = rows(v, sep)
    with _shared_lock:
        _shared[key] = text
        while sum(len(t) for t in _shared.values()) > _SHARED_BYTES and len(_shared) > 1:
            _shared.popitem(last=False)
    return text


def repr_rows(values: np.ndarray, sep: bytes = b" ", end: bytes = b"\n", prefix: bytes = b"") -> bytes:
    """Rows of the (N, K) float64 ``values``, each value as ``repr(float)``."""
    v = _matrix(values, np.float64)
    if v.size == 0:
        return (prefix + end) * len(v) if v.shape[1] == 0 else b""
    a = np.abs(v)
    odd = ((a < 1e-4) & (v != 0)) | (a >= 1e16)  # where repr writes an exponent
    body = _rows(v, sep, end, prefix)
    return _python_rows(body, v, odd.any(axis=1), sep, end, prefix, repr)


def g9_rows(values: np.ndarray, sep: bytes = b" ", end: bytes = b"\n", prefix: bytes = b"") -> bytes:
    """Rows of the (N, K) float64 ``values``, each value as ``'%.9g' % value``."""
    v = _matrix(values, np.float64)
    if v.size == 0:
        return (prefix + end) * len(v) if v.shape[1] == 0 else b""
    a = np.abs(v)
    # %.9g writes a fixed-point number for 1e-4 <= |x| < 1e9 (after rounding to nine digits)
    plain = (a >= 1e-4) & (a < 1e9)
    with np.errstate(divide="ignore", invalid="ignore"):
        exponent = np.floor(np.log10(np.where(plain, a, 1.0)))
    k = np.clip(8 - exponent, 0, 12).astype(np.int64)
    scaled = np.where(plain, a, 1.0) * _POW10[k]
    # log10 may be off by one next to a power of ten: then the product is not a nine-digit number
    plain &= (scaled >= 1e8) & (scaled < 1e9 - 0.5)
    rounded = np.rint(scaled)
    # the product carries at most 6e-8 of rounding error: far from a tie, rint rounds as %.9g
    plain &= np.abs(scaled - np.floor(scaled) - 0.5) > 1e-6
    nine = np.where(plain, np.copysign(rounded / _POW10[k], v), 0.0)
    plain &= nine != np.floor(nine)  # integers: %g writes "5", the float text "5.0"
    body = _rows(nine, sep, end, prefix)
    return _python_rows(body, v, ~plain.all(axis=1), sep, end, prefix, lambda x: "%.9g" % x)


def int_rows(values: np.ndarray, sep: bytes = b" ", end: bytes = b"\n", prefix: bytes = b"") -> bytes:
    """Rows of the (N, K) integer ``values``, each value as ``'%d' % value``."""
    v = _matrix(values, np.int64)
    if v.size == 0:
        return (prefix + end) * len(v) if v.shape[1] == 0 else b""
    return _rows(v, sep, end, prefix)


def int_pair_rows(values: np.ndarray, pair_sep: bytes, sep: bytes = b" ", end: bytes = b"\n",
                  prefix: bytes = b"") -> bytes:
    """Rows of the (N, K) integer ``values`` with every value written twice, joined by
    ``pair_sep`` (OBJ's ``f a/a b/b c/c``): ``'%d%s%d' % (i, pair_sep, i)`` joined by ``sep``."""
    v = _matrix(values, np.int64)
    if v.size == 0:
        return (prefix + end) * len(v) if v.shape[1] == 0 else b""
    if v.min() < 1 or b"," in pair_sep or b"-" in sep + end + prefix:
        return _pairs_slow(v, pair_sep, sep, end, prefix)  # not met by the writers
    # every value twice; _rows marks the comma inside each pair (by its place) for pair_sep
    pairs = np.empty((len(v), 2 * v.shape[1]), dtype=np.int64)
    pairs[:, 0::2] = v
    pairs[:, 1::2] = v
    return _rows(pairs, sep, end, prefix, pair_sep=pair_sep)


def _pairs_slow(v: np.ndarray, pair_sep: bytes, sep: bytes, end: bytes, prefix: bytes) -> bytes:
    """int_pair_rows for any integers and separators, by Python."""
    return b"".join(prefix + sep.join(b"%d%s%d" % (x, pair_sep, x) for x in row) + end for row in v.tolist())


def prefixed(rows: bytes, prefix: bytes) -> bytes:
    """``rows`` (each ended by ``\\n``) with ``prefix`` before every row."""
    if not rows:
        return rows
    return prefix + rows[:-1].replace(b"\n", b"\n" + prefix) + b"\n"


def _matrix(values: np.ndarray, dtype) -> np.ndarray:
    v = np.ascontiguousarray(values, dtype=dtype)
    if v.ndim != 2:
        raise ValueError("values must be 2-D")
    return v


def _rows(values: np.ndarray, sep: bytes, end: bytes, prefix: bytes, pair_sep: bytes | None = None) -> bytes:
    """The (N, K) ``values`` (N, K >= 1) as ``<prefix>a<sep>b<end><prefix>c<sep>d<end>``, from
    orjson's flat ``[a,b,c,d]`` (module docstring). With ``pair_sep`` the values are pairs
    ``(i, i)`` (:func:`int_pair_rows`): each pair's comma becomes ``pair_sep``."""
    k = values.shape[1]
    text = bytearray(orjson.dumps(np.ascontiguousarray(values).reshape(-1), option=_NUMPY))
    chars = np.frombuffer(text, dtype=np.uint8)
    commas = np.flatnonzero(chars == ord(","))
    chars[commas[k - 1::k]] = ord("]")  # the commas between rows
    if pair_sep is not None:
        chars[commas[0::2]] = ord("[")  # (k even: the first, third, ... comma of every row)
    del chars  # give the buffer back before the text is cut
    with memoryview(text) as view:
        body = bytes(view[1:-1])
    if pair_sep is not None:
        if len(pair_sep) == len(sep) == len(end) == 1 and end not in sep + pair_sep + b"0123456789":
            # one byte for one (OBJ's "/", " ", "\n"), then the prefix after every row end, which
            # no other byte is now: two passes over the text instead of four
            body = body.translate(bytes.maketrans(b",][", sep + end + pair_sep))
            return b"".join((prefix, body.replace(end, end + prefix), end)) if prefix else body + end
        body = body.replace(b"[", pair_sep)
    if len(sep) == 1 and not prefix and len(end) == 1:  # one byte for one: a single pass
        return body.translate(bytes.maketrans(b",]", sep + end)) + end
    if sep != b",":
        body = body.replace(b",", sep)
    return b"".join((prefix, body.replace(b"]", end + prefix), end))


def _python_rows(body: bytes, values: np.ndarray, redo: np.ndarray, sep: bytes, end: bytes, prefix: bytes,
                 fmt: Callable[[float], str]) -> bytes:
    """``body`` with the rows in ``redo`` (and any row holding an exponent) formatted by Python."""
    has_e = body.find(b"e") >= 0
    if not has_e and not redo.any():
        return body
    # where each row ends: at the last byte of ``end``, which no number holds
    buf = np.frombuffer(body, dtype=np.uint8)
    ends = np.flatnonzero(buf == end[-1])
    if len(ends) != len(values):  # that byte is in sep or prefix too: every row by Python
        return b"".join(prefix + sep.join(fmt(x).encode("ascii") for x in row) + end for row in values.tolist())
    if has_e:  # an orjson spelling not foreseen above: those rows by Python too
        redo = redo.copy()
        redo[np.searchsorted(ends, np.flatnonzero(buf == ord("e")))] = True
    starts = np.concatenate([[0], ends + 1])
    pieces, at = [], 0
    for r in np.flatnonzero(redo).tolist():
        pieces += [body[at:int(starts[r])],
                   prefix + sep.join(fmt(x).encode("ascii") for x in values[r].tolist()) + end]
        at = int(starts[r + 1])
    pieces.append(body[at:])
    return b"".join(pieces)
