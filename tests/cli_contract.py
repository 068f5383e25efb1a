"""The contract every command keeps on any input (issue 26), checked through click's CliRunner.

Exit 0 with valid output (strict JSON for ``--json``), or a non-zero exit with exactly one line
on stderr and no traceback; files that existed before are unchanged unless the command succeeded.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from click.testing import CliRunner, Result

from knotplan.cli import main


def _snapshot(paths: Iterable[Path]) -> dict[Path, bytes]:
    """Bytes of every watched file, and of every file under a watched directory (a catalogue)."""
    out = {}
    for p in map(Path, paths):
        files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
        out.update({f: f.read_bytes() for f in files if f.is_file()})
    return out


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON token {name}")

    return json.loads(text, parse_constant=refuse)


def check_contract(args: list[str], watch: Iterable[Path] = (), changes: bool = False) -> Result:
    """Invoke ``knotplan ARGS`` and assert the contract; ``watch`` are files that must be
    unchanged on failure (and, unless ``changes``, on success too)."""
    watch = list(watch)
    shown = [a if len(str(a)) <= 80 else f"{str(a)[:80]}..." for a in map(str, args)]
    before = _snapshot(watch)
    result = CliRunner().invoke(main, [str(a) for a in args])
    exc = result.exception
    assert exc is None or isinstance(exc, SystemExit), (
        f"knotplan {shown!r} raised {type(exc).__name__}: {exc}"
    )
    assert "Traceback" not in result.output + result.stderr
    if result.exit_code == 0:
        if "--json" in args:
            _strict_json(result.stdout)
    else:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, f"knotplan {shown!r}: stderr is not one line: {result.stderr!r}"
    if result.exit_code != 0 or not changes:
        after = _snapshot(watch)
        for p, data in before.items():
            assert after.get(p) == data, f"knotplan {shown!r} changed {p} (exit {result.exit_code})"
    return result
