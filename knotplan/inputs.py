"""The input layer every parser goes through: ASCII-only bounded numbers, size-checked files and
depth-checked JSON. Limits are the named constants of :mod:`knotplan.limits`.

>>> bounded_int("12", "segment")
12
>>> bounded_int("²", "segment")
Traceback (most recent call last):
...
knotplan.errors.NotationError: segment must be a positive integer, got '²'
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from knotplan.errors import KnotplanError, NotationError
from knotplan.limits import MAX_JSON_DEPTH, MAX_NUMBER_DIGITS

#: One ASCII number of at most MAX_NUMBER_DIGITS digits (``re.ASCII``: no '²', no '٣').
NUMBER = f"[0-9]{{1,{MAX_NUMBER_DIGITS}}}"
_NUMBER_RE = re.compile(NUMBER, re.ASCII)
_STRING_RE = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


class InputLimitError(KnotplanError):
    """An input beyond one of the documented limits (size, nesting, count)."""


def bounded_int(
    text: str, what: str, lo: int = 1, error: type[KnotplanError] = NotationError
) -> int:
    """``text`` as an int of ASCII digits only, at most MAX_NUMBER_DIGITS long and >= ``lo``."""
    if not isinstance(text, str) or not _NUMBER_RE.fullmatch(text) or int(text) < lo:
        kind = "a positive integer" if lo == 1 else f"an integer >= {lo}"
        raise error(f"{what} must be {kind}, got {clip(text)!r}")
    return int(text)


def clip(text: Any, n: int = 60) -> str:
    """``text`` cut to ``n`` characters (with "...") for quoting input back in an error."""
    s = str(text)
    return s if len(s) <= n else s[:n] + "..."


def check_file_size(path: str | Path, limit: int, what: str) -> int:
    """The size of ``path`` in bytes; :class:`InputLimitError` past ``limit``."""
    size = os.stat(path).st_size
    if size > limit:
        raise InputLimitError(
            f"{path}: {what} is {size:,} bytes, more than the limit of {limit:,} (docs/limits.md)"
        )
    return size


def read_text_bounded(path: str | Path, limit: int, what: str) -> str:
    """UTF-8 text of ``path`` after a size check; one-line errors for binary files."""
    check_file_size(path, limit, what)
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputLimitError(f"{path}: {what} is not UTF-8 text") from None


def json_depth(data: str | bytes) -> int:
    """Deepest nesting of ``[``/``{`` in JSON text (string contents ignored), without recursion."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    bare = np.frombuffer(_STRING_RE.sub(b"", raw), dtype=np.uint8)
    step = np.isin(bare, (ord("["), ord("{"))).astype(np.int64)
    step -= np.isin(bare, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def load_json_bounded(
    data: str | bytes, what: str, error: type[KnotplanError] = InputLimitError
) -> Any:
    """``json.loads`` after checking the nesting depth; NaN/Infinity tokens are refused."""
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise error(f"{what}: JSON nested {depth} deep, more than {MAX_JSON_DEPTH}")
    try:
        return json.loads(data, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise error(f"{what}: not JSON: {exc.msg} (line {exc.lineno})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{what}: not JSON: {exc}") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")
