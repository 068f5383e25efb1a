"""Every example of issue 26 (hostile input and faults), each through the command line."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_contract import check_contract
from mcap.writer import Writer

from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_move
from knotplan.core.notation import format_code, parse_move
from knotplan.io.mcaplog import McapLogger
from knotplan.limits import MAX_CHAIN_POINTS, MAX_LAYOUT_CROSSINGS

DEEP = "[" * 100_000 + "]" * 100_000
HUGE = "1" * 4_400


def fails(args, watch=()):
    result = check_contract(args, watch)
    assert result.exit_code != 0, result.output
    return result.stderr


def kinks(n: int) -> str:
    """The code of ``n`` times R_I+(1,l,-,ccw) from straight, written out directly."""
    return f"po:{''.join(f'{i}U{i}L' for i in range(1, n + 1))}:{'-' * n}:1"


def test_kinks_is_the_code_of_repeated_kinks():
    d = Diagram.straight()
    for _ in range(12):
        d = apply_move(d, parse_move("R_I+(1,l,-,ccw)")).state
    assert format_code(d) == kinks(12)


@pytest.fixture(scope="module")
def catalogue(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cat") / "c.catalogue"
    check_contract(["build", "--max-crossings", "2", "--catalog", path, "--json"])
    return path


# -- data loss ---------------------------------------------------------------------------------
def test_export_onto_its_own_catalogue_is_refused(catalogue):
    err = fails(
        ["export", "--catalog", catalogue, "--format", "json", "-o", catalogue], [catalogue]
    )
    assert "own input" in err


def test_export_from_a_damaged_catalogue_keeps_the_old_output(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("precious\n")
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"SQLite format 3\x00" + b"\x01" * 5000)
    fails(["export", "--catalog", bad, "--format", "json", "-o", out], [out])
    assert out.read_text() == "precious\n"


def test_export_writes_atomically_and_keeps_permissions(catalogue, tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("old")
    out.chmod(0o640)
    check_contract(["export", "--catalog", catalogue, "--format", "csv", "-o", out], changes=True)
    assert out.read_text().startswith("code") or out.read_text() != "old"
    assert out.stat().st_mode & 0o777 == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temporary left behind


def test_execute_log_onto_its_own_plan_is_refused(tmp_path):
    plan = tmp_path / "p.json"
    result = check_contract(["plan", "--to", "overhand", "--json"])
    plan.write_text(result.stdout)
    assert "own input" in fails(["execute", "--plan", plan, "--log", plan], [plan])


def test_plan_drawing_onto_its_cost_file_is_refused(tmp_path):
    costs = tmp_path / "c.svg"
    costs.write_text('base = "paper-table1"\n[costs]\n')
    args = ["plan", "--to", "overhand", "--costs", costs, "--draw", costs]
    assert "own input" in fails(args, [costs])


# -- numbers -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args",
    [
        ["apply", "R_I+(²,l,-,ccw)"],
        ["apply", "R_I+(٣,l,-,ccw)"],
        ["apply", f"R_I+({HUGE},l,-,ccw)"],
        ["apply", f"R_II-({HUGE},2)"],
        ["show", f"po:{HUGE}U{HUGE}L:-:1"],
        ["show", "po:1U1L:-:²"],
        ["show", "--pdata", f"1 2; {HUGE} {HUGE}; - -; U L; 1 2", "--faces", "F1(1)"],
        ["show", "--pdata", "1 2; ² ²; - -; U L; 1 2", "--faces", "F1(1)"],
        ["show", "--pdata", "1 2; 1 1; - -; U L; 1 2", "--faces", f"F1({HUGE}) F2(1)"],
        ["show", "--pdata", "1 2; 1 1; - -; U L; 1 2", "--faces", f"F{HUGE}(1)"],
        ["query", "--crossings", "99999999999999999999"],
    ],
)
def test_numbers_are_one_line_errors(args, catalogue):
    if args[0] == "query":
        args = [*args, "--catalog", catalogue]
    fails(args)


def test_a_segment_beyond_the_state_is_an_inapplicable_move():
    assert "does not exist" in fails(["apply", "R_I+(99,l,-,ccw)"])


@pytest.mark.parametrize(
    "value", ["9" * 400, "inf", "nan", "-1", '"cheap"', "[[[[1]]]]", "1e400", "-inf"]
)
def test_bad_costs_are_refused(tmp_path, value):
    f = tmp_path / "c.toml"
    f.write_text(f'base = "paper-table1"\n[costs]\n"RM_III" = {value}\n')
    assert "RM_III" in fails(["moves", "overhand", "--costs", f, "--json"])


def test_forbidden_cost_is_strict_json_and_never_taken(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('base = "paper-table1"\n[costs]\n"RM_I+(in)" = "forbidden"\n')
    moves = json.loads(check_contract(["moves", "straight", "--costs", f, "--json"]).stdout)
    assert {m["cost"] for m in moves["moves"] if m["class"] == "RM_I+(in)"} == {"forbidden"}
    plan = json.loads(check_contract(["plan", "--to", "overhand", "--costs", f, "--json"]).stdout)
    assert "RM_I+(in)" not in {s["class"] for s in plan["steps"]}


# -- structure and size ------------------------------------------------------------------------
def test_deep_json_everywhere(tmp_path):
    for name in ("chain.json", "plan.json"):
        (tmp_path / name).write_text(DEEP)
    assert "nested" in fails(["recognize", tmp_path / "chain.json"])
    assert "nested" in fails(
        ["execute", "--plan", tmp_path / "plan.json", "--log", tmp_path / "l.mcap"]
    )
    toml = tmp_path / "c.toml"
    toml.write_text("[costs]\nx = " + DEEP + "\n")
    fails(["plan", "--to", "overhand", "--costs", toml])


def test_npy_header_claiming_a_huge_array(tmp_path):
    hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }"
    hdr = hdr.ljust(117) + "\n"
    f = tmp_path / "huge.npy"
    f.write_bytes(b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr.encode() + b"\0" * 64)
    assert "limit" in fails(["recognize", f])


def test_a_huge_integer_in_a_json_chain(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"points": [[10**400, 0, 0], [0, 0, 0]]}))
    assert "not a numeric array" in fails(["recognize", f])


def test_pickled_npy_is_never_unpickled(tmp_path):
    f = tmp_path / "obj.npy"
    np.save(f, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    assert "never unpickled" in fails(["recognize", f])


@pytest.mark.slow
def test_million_point_chain_is_refused(tmp_path):
    f = tmp_path / "million.csv"
    t = np.linspace(0.0, 1.0, 1_000_000)
    np.savetxt(f, np.c_[t, 0 * t, 0 * t], delimiter=",", fmt="%.6f")
    assert f"{MAX_CHAIN_POINTS:,}" in fails(["recognize", f])


@pytest.mark.slow
def test_drawing_a_2500_crossing_state_is_refused(tmp_path):
    code = kinks(2_500)
    for cmd, out in (("draw", "k.svg"), ("embed", "k.csv")):
        err = fails([cmd, code, "-o", tmp_path / out])
        assert f"at most {MAX_LAYOUT_CROSSINGS}" in err
    assert not list(tmp_path.iterdir())


# -- no end ------------------------------------------------------------------------------------
def test_plan_runs_out_of_time_in_one_line():
    t0 = time.monotonic()
    err = fails(["plan", "--to", "overhand", "--moves", "both", "-k", "10", "--timeout", "1"])
    assert "--timeout 1" in err and time.monotonic() - t0 < 30


def test_plan_runs_out_of_expansions_in_one_line():
    err = fails(
        ["plan", "--to", "overhand", "--moves", "both", "-k", "10", "--max-expansions", "500"]
    )
    assert "--max-expansions 500" in err and "after 500 expansions" in err


@pytest.mark.slow
def test_moves_on_a_thousand_kinks_returns_a_bounded_list():
    t0 = time.monotonic()
    rec = json.loads(check_contract(["moves", kinks(1_000), "--json"]).stdout)
    assert len(rec["moves"]) == 100 and rec["count"] > 10**6
    assert time.monotonic() - t0 < 60


def _looped(catalogue: Path, tmp_path: Path) -> Path:
    """A copy of the catalogue whose first two 2-crossing states are each other's predecessor
    (the manifest's byte sizes updated, so only the loop is wrong)."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "loop.catalogue"
    shutil.copytree(catalogue, path)
    f = next(path.glob("states-02-*.parquet"))
    table = pq.read_table(f)
    ids, pred = table["id"].to_pylist(), table["pred"].to_pylist()
    pred[0], pred[1] = ids[1], ids[0]
    table = table.set_column(table.schema.get_field_index("pred"), "pred", pa.array(pred))
    pq.write_table(table, f)
    manifest = json.loads((path / "catalogue.json").read_text())
    manifest["files"][f.name]["bytes"] = f.stat().st_size
    (path / "catalogue.json").write_text(json.dumps(manifest))
    return path


def _cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "knotplan.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_looping_predecessors_end(catalogue, tmp_path):
    path = _looped(catalogue, tmp_path)
    try:
        res = _cli("query", "--catalog", path, "--crossings", "2", "--plan", timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail("query --plan never returned on a catalogue whose predecessors loop")
    assert res.returncode != 0 and len(res.stderr.strip().splitlines()) == 1


# -- wrong answers on odd input ----------------------------------------------------------------
@pytest.mark.parametrize("moves", [[""], ["   "], [" -> ; "]])
def test_apply_without_a_move_is_an_error(moves):
    assert "no move" in fails(["apply", *moves])


def test_replay_of_a_foreign_mcap(tmp_path):
    f = tmp_path / "other.mcap"
    with open(f, "wb") as stream:
        w = Writer(stream)
        w.start("other-tool", "")
        sid = w.register_schema("Pose", "jsonschema", b"{}")
        cid = w.register_channel("/pose", "json", sid)
        for i in range(5):
            w.add_message(cid, i, json.dumps({"x": i}).encode(), i)
        w.finish()
    assert "not a knotplan log" in fails(["replay", f])


@pytest.mark.parametrize(
    "msg", [[1, 2], {"step": "x"}, {"step": 0, "points": "abc"}, {"step": 0, "points": [1, 2]}, 7]
)
def test_odd_messages_in_a_knotplan_log(tmp_path, msg):
    f = tmp_path / "run.mcap"
    with McapLogger(f) as lg:
        lg.metadata("knotplan", {"plan": []})
        lg._write("/rope_points", 0.0, msg) if isinstance(msg, dict) else None
    res = check_contract(["replay", f, "--json"])
    assert res.exit_code in (0, 2)


def test_deep_json_in_an_mcap_message(tmp_path):
    f = tmp_path / "run.mcap"
    with open(f, "wb") as stream:
        w = Writer(stream)
        w.start("knotplan", "")
        w.add_metadata("knotplan", {"plan": "[]"})
        cid = w.register_channel("/steps", "json", w.register_schema("s", "jsonschema", b"{}"))
        w.add_message(cid, 0, DEEP.encode(), 0)
        w.finish()
    result = check_contract(["replay", f])
    assert result.exit_code == 2 and "nested" in result.stderr


def test_damaged_meta_table(catalogue, tmp_path):
    import shutil

    path = tmp_path / "meta.catalogue"
    shutil.copytree(catalogue, path)
    manifest = json.loads((path / "catalogue.json").read_text())
    manifest["settings"] = "{"
    (path / "catalogue.json").write_text(json.dumps(manifest))
    for cmd in ("stats", "query"):
        fails([cmd, "--catalog", path])


@pytest.mark.slow
def test_two_builds_to_one_catalogue_path(tmp_path):
    """Two builds at once to one path: one wins (or the second is refused), never both lose."""
    path = tmp_path / "c.catalogue"
    cmd = [sys.executable, "-m", "knotplan.cli", "build", "--max-crossings", "4"]
    procs = [
        subprocess.Popen([*cmd, "--catalog", str(path)], stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600)[1] for p in procs]
    codes = [p.returncode for p in procs]
    assert 0 in codes, outs
    for code, err in zip(codes, outs, strict=True):
        assert "Traceback" not in err
        if code != 0:
            assert len(err.strip().splitlines()) == 1, err
    stats = _cli("stats", "--catalog", path, "--json")
    assert stats.returncode == 0 and json.loads(stats.stdout)["total"] > 0


@pytest.mark.slow
def test_terminated_execute_keeps_the_previous_log(tmp_path):
    log = tmp_path / "run.mcap"
    log.write_bytes(b"previous log")
    cmd = [sys.executable, "-m", "knotplan.cli", "execute", "--to", "overhand", "--log", str(log)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(5)  # started: imports done, the temporary log open
    proc.terminate()
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode != 0 and err.strip().splitlines() == ["Error: terminated by signal 15"]
    assert log.read_bytes() == b"previous log" and [p.name for p in tmp_path.iterdir()] == [
        log.name
    ]
