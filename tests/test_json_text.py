"""report.json's fast writer has the bytes of ``json.dumps(data, indent=...)``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontex_sfm.files import LONG_LIST, json_text, write_json_atomic

NAMES = ["IMG_0001.JPG", "fö/ö\"x\\y.jpg", "a\nb\tc", "\u2603 snow", "", None]


def report_like(rng: np.random.Generator, n: int) -> dict:
    return {"faces": n, "view_per_face": rng.integers(-1, 30, n).tolist(),
            "photo_per_face": [NAMES[i] for i in rng.integers(0, len(NAMES), n)],
            "nested": {"lists": [rng.integers(-2**62, 2**62, LONG_LIST).tolist(), [1, 2]],
                       "bools": [True, False] * LONG_LIST, "mixed": [1, "a", None] * LONG_LIST,
                       "floats": [0.5, 1e-7] * LONG_LIST, "empty": [], "tuple": tuple(range(LONG_LIST)),
                       "none": [None] * LONG_LIST},
            "huge_ints": [2**70, -2**80] * LONG_LIST, "photos": ["a.jpg", "b.jpg"]}


@pytest.mark.parametrize("indent", [1, 2, 0, None, "\t"])
def test_json_text_is_json_dumps(indent):
    data = report_like(np.random.default_rng(0), 3 * LONG_LIST)
    assert json_text(data, indent) == json.dumps(data, indent=indent)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=4), children, max_size=4),
    max_leaves=12)


@settings(max_examples=100, deadline=None)
@given(data=json_values, ints=st.lists(st.integers(-2**63, 2**63 - 1), min_size=1, max_size=3),
       strs=st.lists(st.none() | st.text(max_size=6), min_size=1, max_size=3), indent=st.sampled_from([None, 0, 1, 3]))
def test_json_text_with_long_lists_anywhere(data, ints, strs, indent):
    long_ints = (ints * LONG_LIST)[:LONG_LIST]
    long_strs = (strs * LONG_LIST)[:LONG_LIST + 1]
    doc = {"a": data, "b": [long_ints, {"c": long_strs}], "d": long_ints}
    assert json_text(doc, indent) == json.dumps(doc, indent=indent)


def test_write_json_atomic_writes_the_json_text(tmp_path):
    data = report_like(np.random.default_rng(1), LONG_LIST)
    path = write_json_atomic(tmp_path / "report.json", data)
    assert path.read_text() == json.dumps(data, indent=1) + "\n"
    assert json.loads(path.read_text()) == json.loads(json.dumps(data))
