"""Atomic output files: written beside the target under a unique name and renamed into place
(:func:`os.replace`) only when writing succeeded, so a failed or interrupted command never leaves
a half-written file or destroys the one that was there; and never onto the command's own input.

Two processes writing the same path each use their own temporary file; the last rename wins.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from knotplan.errors import KnotplanError


class OutputError(KnotplanError):
    """An output path that would overwrite an input of the same command."""


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_not_input(path: str | Path, inputs: Iterable[str | Path | None]) -> None:
    """Refuse an output ``path`` that is (or links to) one of ``inputs``."""
    out = Path(path)
    for src in inputs:
        if src is None:
            continue
        if _same(out, Path(src)) or out.resolve() == Path(src).resolve():
            raise OutputError(f"{path}: refusing to overwrite the command's own input {src}")


def _mode_for(target: Path) -> int:
    """The permissions the output gets: those of the file it replaces, else 0o666 less umask."""
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: str | Path, inputs: Iterable[str | Path | None] = ()) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) that replaces ``path`` on success."""
    target = Path(path)
    check_not_input(target, inputs)
    if target.is_dir():
        raise OutputError(f"{path}: is a directory")
    try:
        fd, tmp = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}"
        )
    except OSError as exc:
        raise OutputError(f"{path}: cannot write there ({exc.strerror})") from None
    os.close(fd)
    os.chmod(tmp, _mode_for(target))
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_output(
    path: str | Path, inputs: Iterable[str | Path | None] = (), binary: bool = False
) -> Iterator[IO]:
    """An open file (text UTF-8, or ``binary``) whose content replaces ``path`` on success."""
    with atomic_path(path, inputs) as tmp:
        mode = "wb" if binary else "w"
        with open(tmp, mode, **({} if binary else {"encoding": "utf-8"})) as f:
            yield f


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_output(path) as f:
        f.write(text)
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path, binary=True) as f:
        f.write(data)
    return Path(path)
