"""Catalogue: counts (spec check 5), fast vs reference builder, edges, plans, storage, CLI."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import networkx as nx
import pytest
from click.testing import CliRunner

from knotplan.catalogue.enumerate import children
from knotplan.catalogue.store import (
    BuildSettings,
    build_catalogue,
    edges_of,
    get_state,
    iter_states,
    open_catalogue,
    partial_path,
    plan_from_straight,
    query,
    stats,
    stored_edges,
)
from knotplan.cli import main
from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_move
from knotplan.core.notation import parse_code, parse_move
from knotplan.errors import CatalogueError

SHADOWS = [1, 4, 30, 264, 2490, 24432]
A054993 = [1, 2, 8, 42, 260, 1796, 13396]
COLS = "code, crossings, pdata, face_list, gauss, i_face, i_outer, t_face, t_outer, cost, knot"


def shadow_counts(n_max: int) -> tuple[list[int], list[int]]:
    level, total, outer = [Diagram.straight()], [1], [1]
    for _ in range(n_max):
        level = [c for p in level for c in children(p)]
        total.append(len(level))
        outer.append(sum(d.endpoint_in_outer("I") and d.endpoint_in_outer("T") for d in level))
    return total, outer


def test_shadow_counts_and_a054993():
    total, outer = shadow_counts(5)
    assert total == SHADOWS
    assert outer == A054993[:6]


@pytest.mark.slow
def test_a054993_six():
    assert shadow_counts(6)[1] == A054993


@pytest.fixture(scope="module")
def cats(tmp_path_factory):
    """Fast and reference (generic) catalogues through 3 crossings, both with edges."""
    d = tmp_path_factory.mktemp("cat")
    fast, slow = d / "fast.sqlite", d / "slow.sqlite"
    build_catalogue(BuildSettings(3, edges=True), fast, builder="fast")
    build_catalogue(BuildSettings(3, edges=True), slow, builder="generic")
    return fast, slow


@pytest.fixture(scope="module")
def cat4(tmp_path_factory):
    path = tmp_path_factory.mktemp("cat4") / "c4.sqlite"
    build_catalogue(BuildSettings(4), path)
    return path


def test_fast_matches_reference(cats):
    fast, slow = (open_catalogue(p) for p in cats)
    a = {r[0]: r for r in fast.execute(f"SELECT {COLS} FROM state_info")}
    b = {r[0]: r for r in slow.execute(f"SELECT {COLS} FROM state_info")}
    assert len(a) == 2241
    assert a == b  # same codes, texts, endpoint faces, costs and knot types
    edges = "SELECT * FROM edge_info"
    assert set(fast.execute(edges)) == set(slow.execute(edges))


def test_predecessor_moves_reach_the_state(cats):
    """Every stored edge of the fast builder is a real move: pred --move--> state, same class."""
    conn = open_catalogue(cats[0])
    for e in stored_edges(conn):
        step = apply_move(parse_code(e.src)[0], parse_move(e.move))
        assert step.state == parse_code(e.dst)[0], e
        assert step.cost_class == e.cost_class


def test_edges_stored_equal_on_demand(cats):
    conn = open_catalogue(cats[0])
    stored = set(stored_edges(conn))
    generated = {e for rec in iter_states(conn) for e in edges_of(conn, rec["code"])}
    assert stored == generated


def test_plan_from_straight_overhand(cat4):
    conn = open_catalogue(cat4)
    plan = plan_from_straight(conn, "po:1U2L3U1L2U3L:---:1")
    assert [m for m, *_ in plan] == ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]
    assert sum(c for _m, _k, c, _s in plan) == 17
    rec = get_state(conn, "po:1U2L3U1L2U3L:---:1")
    assert rec["cost"] == 17 and rec["knot"] == "m3_1" and rec["i_outer"] and rec["t_outer"]


def test_plans_are_consistent(cat4):
    """Replaying a stored plan from straight reaches the state at the stored cost."""
    conn = open_catalogue(cat4)
    for rec in query(conn, crossings=4, limit=300):
        d = Diagram.straight()
        total = 0.0
        for move, _cls, cost, code in plan_from_straight(conn, rec["code"]):
            d = apply_move(d, parse_move(move)).state
            total += cost
            assert parse_code(code)[0] == d
        assert total == rec["cost"]


def test_stats_and_query(cat4):
    conn = open_catalogue(cat4)
    s = stats(conn)
    assert s["by_crossings"] == {"0": 1, "1": 8, "2": 120, "3": 2112, "4": 39840}
    assert s["total"] == 42081
    assert s["shadows_by_crossings"] == {str(n): c for n, c in enumerate(SHADOWS[:5])}
    assert s["settings"]["max_crossings"] == 4
    assert s["settings"]["moves"] == ["R_I+", "C_I+", "C_T+"]
    oo = conn.execute(
        "SELECT crossings, COUNT(*) FROM shadows WHERE i_outer AND t_outer "
        "GROUP BY crossings ORDER BY crossings"
    ).fetchall()
    assert [c for _n, c in oo] == A054993[:5]
    assert s["by_endpoints"]["I outer, T outer"] == sum(c << n for n, c in oo)
    assert {"0_1", "3_1", "m3_1", "4_1"} <= set(s["by_knot"])
    rows = query(conn, crossings=3, knot="m3_1", limit=None)
    assert rows and all(r["knot"] == "m3_1" and r["crossings"] == 3 for r in rows)
    rows = query(conn, crossings=2, i_face="outer", t_face="inner", limit=None)
    assert (
        len(rows)
        == conn.execute(
            "SELECT COUNT(*) FROM state_info WHERE crossings=2 AND i_outer AND NOT t_outer"
        ).fetchone()[0]
    )


def test_generic_settings_small(tmp_path):
    """Sphere and unoriented builds run on the generic path and shrink the plane counts."""
    counts = {}
    for surface in ("plane", "sphere"):
        for ends in ("oriented", "unoriented"):
            p = tmp_path / f"{surface}-{ends}.sqlite"
            build_catalogue(BuildSettings(2, surface, ends), p)
            counts[surface, ends] = stats(open_catalogue(p))["total"]
    assert counts["plane", "oriented"] == 129
    assert counts["sphere", "unoriented"] < counts["sphere", "oriented"] < 129
    assert counts["plane", "unoriented"] < 129


# -- storage safety --------------------------------------------------------------------------
def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.xdist_group("subprocess-build")  # _producers_of looks at every build process
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_interrupted_build_leaves_previous_catalogue(tmp_path, sig):
    path = tmp_path / "cat.sqlite"
    build_catalogue(BuildSettings(1), path)
    before = digest(path)
    env = {**os.environ, "KNOTPLAN_CATALOG": str(path)}
    # A shell that starts jobs in the background hands them SIGINT ignored; the test needs the
    # default disposition (what a terminal's Ctrl-C meets).
    proc = subprocess.Popen(
        [sys.executable, "-m", "knotplan.cli", "build", "--max-crossings", "6", "--json"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    part = partial_path(path)
    deadline = time.time() + 60
    while time.time() < deadline and not (part.exists() and part.stat().st_size > 0):
        time.sleep(0.05)
    time.sleep(1.0)
    assert proc.poll() is None, "build finished before it could be interrupted"
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert digest(path) == before
    assert stats(open_catalogue(path))["total"] == 9
    build_catalogue(BuildSettings(2), path)  # a stale .partial does not get in the way
    assert stats(open_catalogue(path))["total"] == 129
    assert not part.exists()
    deadline = time.time() + 20  # a producer notices its parent is gone at its next send
    while _producers_of(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _producers_of(proc.pid), "the forked shadow producer outlived its parent"


def _producers_of(pid: int) -> list[str]:
    """Processes whose parent is ``pid`` or that were re-parented from it (same command line)."""
    out = subprocess.run(["ps", "-eo", "pid,ppid,args"], capture_output=True, text=True).stdout
    return [
        line
        for line in out.splitlines()[1:]
        if "knotplan.cli build --max-crossings 6" in line and line.split()[0] != str(pid)
    ]


def test_damaged_and_foreign_files(tmp_path, cat4):
    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"this is not a database\n" * 50)
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as c:
        c.execute("CREATE TABLE things(x)")
    truncated = tmp_path / "trunc.sqlite"
    truncated.write_bytes(cat4.read_bytes()[:8192])
    for bad in (garbage, foreign, truncated, tmp_path / "missing.sqlite"):
        with pytest.raises(CatalogueError):
            conn = open_catalogue(bad)
            stats(conn)  # a truncated file may open; reading it must fail cleanly
    result = CliRunner().invoke(main, ["stats", "--catalog", str(garbage)])
    assert result.exit_code == 1
    assert result.output.strip().count("\n") == 0 and "not a knotplan catalogue" in result.output


# -- CLI -------------------------------------------------------------------------------------
def test_cli_build_stats_query_export(tmp_path):
    path = str(tmp_path / "c.sqlite")
    run = CliRunner().invoke
    r = run(main, ["build", "--max-crossings", "2", "--edges", "--catalog", path, "--json"])
    assert r.exit_code == 0, r.output
    r = run(main, ["stats", "--catalog", path, "--json"])
    s = json.loads(r.output)
    assert s["by_crossings"] == {"0": 1, "1": 8, "2": 120} and s["total"] == 129
    assert s["settings"]["edges"] is True and s["edges"] > 0
    assert run(main, ["stats", "--catalog", path]).exit_code == 0
    r = run(
        main,
        [
            "query",
            "--catalog",
            path,
            "--crossings",
            "2",
            "--ends-outer",
            "--limit",
            "0",
            "--plan",
            "--json",
        ],
    )
    rows = json.loads(r.output)["states"]
    assert len(rows) == 8 * 4 and all(x["i_outer"] and x["t_outer"] for x in rows)
    assert all(len(x["plan"]) == 2 for x in rows)
    assert run(main, ["query", "--catalog", path, "--I", "inner"]).exit_code == 0
    gml = tmp_path / "c.graphml"
    r = run(main, ["export", "--catalog", path, "--format", "graphml", "-o", str(gml)])
    assert r.exit_code == 0, r.output
    g = nx.read_graphml(gml)
    assert g.number_of_nodes() == 129 and g.number_of_edges() == s["edges"]
    assert g.nodes["po:::1"]["cost"] == 0.0
    r = run(main, ["export", "--catalog", path, "--format", "json"])
    lines = [json.loads(x) for x in r.output.splitlines()]
    assert sum(x["type"] == "state" for x in lines) == 129
    assert sum(x["type"] == "edge" for x in lines) == s["edges"]
    csv_file = tmp_path / "c.csv"
    r = run(
        main, ["export", "--catalog", path, "--format", "csv", "-o", str(csv_file), "--no-edges"]
    )
    assert r.exit_code == 0 and len(csv_file.read_text().splitlines()) == 130
    r = run(main, ["build", "--max-crossings", "1", "--moves", "R_X", "--catalog", path])
    assert r.exit_code == 1 and "unknown move kind" in r.output


def test_fast_predecessor_keys_match_inverse_moves():
    """The fast builder's shortcut for C_T- / R_I- predecessors equals apply_move's, n <= 4."""
    from knotplan.catalogue.enumerate import _key, _removed
    from knotplan.core.moves import Move

    level = [Diagram.straight()]
    for _ in range(4):
        level = [c for p in level for c in children(p)]
        for s in level:
            n, c = s.n, s.word[-1]
            a = s.passages_of[c][0]
            lost = {2 * n + 1} | ({2 * n} if a == 2 * n - 2 else set())
            want = _key(apply_move(s, Move("C_T-")).state)
            assert _removed(s, (a, 2 * n - 1), lost) == want
            for j in range(2 * n - 1):
                if s.word[j] == s.word[j + 1]:
                    want = _key(apply_move(s, Move("R_I-", (j + 2,))).state)
                    assert _removed(s, (j, j + 1), {j + 2}) == want


def test_forked_producer_matches_in_process(cat4, tmp_path):
    """Level 4 runs in a producer process by default; the in-process path gives the same rows."""
    from knotplan.catalogue.enumerate import build_fast
    from knotplan.catalogue.store import CatalogueWriter

    path = tmp_path / "inproc.sqlite"
    settings = BuildSettings(4)
    writer = CatalogueWriter(path, settings)
    build_fast(settings, writer, fork=False)
    writer.commit()
    q = f"SELECT id, {COLS}, pred_code, pred_move FROM state_info ORDER BY id"
    assert open_catalogue(path).execute(q).fetchall() == open_catalogue(cat4).execute(q).fetchall()
