"""Atomic outputs: nothing replaced unless writing succeeded; never onto a command's input."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from knotplan.files import OutputError, atomic_output, atomic_path, check_not_input


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "out.txt"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(out) as f:
        f.write("half")
        raise RuntimeError("disk full")
    assert out.read_text() == "old" and os.listdir(tmp_path) == ["out.txt"]


def test_success_replaces_and_keeps_permissions(tmp_path):
    out = tmp_path / "out.txt"
    out.write_text("old")
    out.chmod(0o600)
    with atomic_output(out) as f:
        f.write("new")
    assert out.read_text() == "new" and out.stat().st_mode & 0o777 == 0o600


def test_refuses_own_input_also_through_a_link(tmp_path):
    src = tmp_path / "in.sqlite"
    src.write_text("data")
    (tmp_path / "link").symlink_to(src)
    for out in (src, tmp_path / "link", tmp_path / "." / "in.sqlite"):
        with pytest.raises(OutputError, match="own input"):
            check_not_input(out, [None, src])
    assert src.read_text() == "data"


def test_two_writers_to_one_path_never_share_a_temporary(tmp_path):
    out = tmp_path / "run.mcap"
    with atomic_path(out) as first, atomic_path(out) as second:
        assert first != second and first.suffix == second.suffix == ".mcap"
        first.write_text("first")
        second.write_text("second")
    assert out.read_text() == "first" and os.listdir(tmp_path) == ["run.mcap"]


WRITER = """
import sys, time
from knotplan.files import atomic_output
with atomic_output(sys.argv[1]) as f:
    for i in range(200):
        f.write(sys.argv[2] * 1000 + "\\n")
        f.flush()
        time.sleep(0.002)
"""


def test_two_processes_one_path_last_writer_wins_cleanly(tmp_path):
    out = tmp_path / "export.json"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(out), tag]) for tag in ("a", "b")]
    assert [p.wait(timeout=60) for p in procs] == [0, 0]
    lines = out.read_text().splitlines()
    assert len(lines) == 200 and len(set(lines)) == 1  # one writer's whole file, not a mix
    assert os.listdir(tmp_path) == ["export.json"]
