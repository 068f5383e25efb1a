"""The input layer: bounded ASCII numbers, JSON depth, file sizes."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from knotplan.errors import NotationError
from knotplan.inputs import (
    InputLimitError,
    bounded_int,
    check_file_size,
    clip,
    json_depth,
    load_json_bounded,
)
from knotplan.limits import MAX_JSON_DEPTH, MAX_NUMBER_DIGITS


@given(st.integers(1, 10**MAX_NUMBER_DIGITS - 1))
def test_bounded_int_reads_ascii_numbers(n):
    assert bounded_int(str(n), "x") == n


@given(st.text(max_size=12))
def test_bounded_int_is_int_or_notation_error(text):
    try:
        n = bounded_int(text, "x")
    except NotationError:
        return
    assert text.isascii() and text.isdigit() and str(n) == text.lstrip("0") and n >= 1


@pytest.mark.parametrize("text", ["²", "٣", "１", "0", "-1", " 1", "1" * 4_400, "1" * 10])
def test_bounded_int_refuses(text):
    with pytest.raises(NotationError, match="positive integer"):
        bounded_int(text, "x")


json_docs = st.recursive(
    st.none() | st.integers() | st.text(alphabet='[]{}"\\ab', max_size=5),
    lambda kids: (
        st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=3), kids, max_size=3)
    ),
    max_leaves=20,
)


def _depth(obj) -> int:
    if isinstance(obj, list):
        return 1 + max(map(_depth, obj), default=0)
    if isinstance(obj, dict):
        return 1 + max(map(_depth, obj.values()), default=0)
    return 0


@given(json_docs)
def test_json_depth_agrees_with_the_recursive_reference(obj):
    assert json_depth(json.dumps(obj)) == _depth(obj)


def test_load_json_bounded_refuses_deep_and_non_strict_json():
    assert load_json_bounded("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH, "x") is not None
    with pytest.raises(InputLimitError, match="nested"):
        load_json_bounded("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1), "x")
    for text in ("[NaN]", '{"a": Infinity}', "[-Infinity]", "{"):
        with pytest.raises(InputLimitError, match="not JSON"):
            load_json_bounded(text, "x")


def test_check_file_size(tmp_path):
    f = tmp_path / "f"
    f.write_bytes(b"x" * 10)
    assert check_file_size(f, 10, "file") == 10
    with pytest.raises(InputLimitError, match="more than the limit"):
        check_file_size(f, 9, "file")


def test_clip():
    assert clip("abc") == "abc" and clip("a" * 100, 5) == "aaaaa..."
