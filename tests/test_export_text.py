"""The vectorised number text of the OBJ and VRML97 writers has the bytes of Python's own
formatting (``repr``, ``%.9g``, ``%d``), so the files read back the same values as before."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from frontex_sfm.export.text import g9_rows, int_pair_rows, int_rows, prefixed, repr_rows, shared_rows


def python_rows(fmt: str, values: np.ndarray, sep: str = " ", end: str = "\n", prefix: str = "") -> bytes:
    """The reference: every row through Python's ``%`` operator."""
    return "".join(prefix + sep.join(fmt % x for x in row) + end
                   for row in np.asarray(values).tolist()).encode("ascii")


def hostile_floats(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random bit patterns, every magnitude, ties at nine digits, and the special values."""
    bits = rng.integers(0, 2**64, size=(n, 3), dtype=np.uint64).view(np.float64)
    bits[~np.isfinite(bits)] = 0.5
    wide = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-12, 20, size=(n, 3))
    ties = (rng.integers(10**8, 10**9, (n, 3)) + 0.5) / 10.0 ** rng.integers(0, 13, (n, 3))
    texels = (rng.integers(0, 8192, (n, 3)) + 0.5) / rng.integers(1, 8193, (n, 3))
    special = np.array([[0.0, -0.0, 1.0], [1e-4, 9.9999999995e-5, 0.99999999995], [5.0, 1e9, 999999999.5],
                        [1e16, 1e-5, 0.5], [0.1, 0.2, 0.30000000000000004], [123456789.5, 0.1234567895, 1.2345678950e-4],
                        [5e-324, -1.7976931348623157e308, 2.2250738585072014e-308], [1e15, 9999999999999998.0, -1e-4]])
    return np.vstack([bits, wide, ties, texels, rng.normal(size=(n, 3)) * 10 + 4.5e5, special])


@pytest.mark.parametrize("seed", [0, 1])
def test_float_rows_have_pythons_bytes(seed):
    v = hostile_floats(np.random.default_rng(seed), 50_000)
    assert repr_rows(v) == python_rows("%r", v)
    assert repr_rows(v, b", ") == python_rows("%r", v, ", ")
    assert g9_rows(v) == python_rows("%.9g", v)
    assert g9_rows(v[:, :2], b",") == python_rows("%.9g", v[:, :2], ",")
    # as the writers use them: their own line ends and prefixes
    assert repr_rows(v, b" ", b",\n") == python_rows("%r", v, " ", ",\n")
    assert repr_rows(v, b" ", prefix=b"v ") == python_rows("%r", v, prefix="v ")
    assert g9_rows(v[:, :2], b" ", b",\n", b"vt ") == python_rows("%.9g", v[:, :2], " ", ",\n", "vt ")
    # an end whose last byte is also in the separator: still Python's bytes
    assert repr_rows(v[:1000], b"; ", b";") == python_rows("%r", v[:1000], "; ", ";")


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=2, max_side=6),
                  elements=st.floats(allow_nan=False, allow_infinity=False)))
def test_float_rows_of_any_finite_values(v):
    assert repr_rows(v) == python_rows("%r", v)
    assert g9_rows(v) == python_rows("%.9g", v)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.int64, hnp.array_shapes(min_dims=2, max_dims=2, max_side=6),
                  elements=st.integers(-2**62, 2**62)))
def test_int_rows_of_any_integers(v):
    assert int_rows(v, b", ") == python_rows("%d", v, ", ")
    assert int_pair_rows(v, b"/") == python_rows("%s", [[f"{x}/{x}" for x in row] for row in v.tolist()])


def test_face_rows_as_the_writers_use_them():
    rng = np.random.default_rng(2)
    faces = rng.integers(0, 3_000_000, (100_000, 3))
    assert int_rows(faces, b", ", end=b", -1,\n") == \
        "".join("%d, %d, %d, -1,\n" % tuple(f) for f in faces.tolist()).encode()
    one = faces + 1
    assert int_pair_rows(one, b"/", prefix=b"f ") == \
        "".join("f %d/%d %d/%d %d/%d\n" % (a, a, b, b, c, c) for a, b, c in one.tolist()).encode()
    assert prefixed(b"", b"v ") == b"" and repr_rows(np.zeros((0, 3))) == b""


def test_shared_rows_are_the_rows_and_follow_the_values():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(1000, 3))
    first = shared_rows(repr_rows, v)
    assert first == repr_rows(v) and shared_rows(repr_rows, v.copy()) is first
    w = v.copy()
    w[17, 1] += 1e-12
    assert shared_rows(repr_rows, w) == repr_rows(w) != first
    assert shared_rows(g9_rows, v) == g9_rows(v)
