"""Catalogue: kernel vs generic builder, plans, stats and queries, storage safety, CLI."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import networkx as nx
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from knotplan.catalogue.build import build_catalogue
from knotplan.catalogue.read import (
    STATE_COLS,
    edges_of,
    get_state,
    iter_states,
    plan_from_straight,
    query,
    stats,
    stored_edges,
)
from knotplan.catalogue.store import BuildSettings, lock_path, open_catalogue, partial_path
from knotplan.catalogue.writer import CatalogueWriter
from knotplan.cli import main
from knotplan.core.diagram import Diagram
from knotplan.core.moves import ALL_KINDS, apply_move
from knotplan.core.notation import parse_code, parse_move
from knotplan.errors import CatalogueError

# On one xdist worker: a fresh checkout compiles the numba kernels (about a minute) once.
pytestmark = pytest.mark.xdist_group("numba-kernels")

SHADOWS = [1, 4, 30, 264, 2490]
A054993 = [1, 2, 8, 42, 260]
KEYS = tuple(k for k in STATE_COLS if not k.startswith("pred"))


@pytest.fixture(scope="module")
def cats(tmp_path_factory):
    """Kernel and reference (generic) catalogues through 3 crossings, both with edges."""
    d = tmp_path_factory.mktemp("cat")
    fast, slow = d / "fast.catalogue", d / "slow.catalogue"
    build_catalogue(BuildSettings(3, edges=True), fast, builder="fast")
    build_catalogue(BuildSettings(3, edges=True), slow, builder="generic")
    return fast, slow


@pytest.fixture(scope="module")
def cat4(tmp_path_factory):
    path = tmp_path_factory.mktemp("cat4") / "c4.catalogue"
    build_catalogue(BuildSettings(4), path)
    return path


def records(path) -> dict:
    return {r["code"]: tuple(r[k] for k in KEYS) for r in iter_states(open_catalogue(path))}


def test_kernel_matches_reference(cats):
    a, b = (records(p) for p in cats)
    assert len(a) == 2241
    assert a == b  # same codes, texts, endpoint faces, costs and knot types


def test_kernel_edges_equal_the_reference(cats):
    fast, slow = (stored_edges(open_catalogue(p)) for p in cats)
    assert len(fast) == len(slow) and set(fast) == set(slow)


def test_stored_edges_are_real_moves_and_equal_on_demand(cats):
    cat = open_catalogue(cats[1])
    stored = stored_edges(cat)
    for e in stored[:400]:
        step = apply_move(parse_code(e.src)[0], parse_move(e.move))
        assert step.state == parse_code(e.dst)[0], e
        assert step.cost_class == e.cost_class
    small = [r["code"] for r in iter_states(cat) if r["crossings"] <= 2]  # 129 of 2241 (time)
    generated = {e for code in small for e in edges_of(cat, code)}
    assert {e for e in stored if e.src in set(small)} == generated


def test_plan_from_straight_overhand(cat4):
    cat = open_catalogue(cat4)
    plan = plan_from_straight(cat, "po:1U2L3U1L2U3L:---:1")
    assert [m for m, *_ in plan] == ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]
    assert sum(c for _m, _k, c, _s in plan) == 17
    rec = get_state(cat, "po:1U2L3U1L2U3L:---:1")
    assert rec["cost"] == 17 and rec["knot"] == "m3_1" and rec["i_outer"] and rec["t_outer"]


def test_plans_are_consistent(cat4):
    """Replaying a stored plan from straight reaches the state at the stored cost."""
    cat = open_catalogue(cat4)
    for rec in query(cat, crossings=4, limit=120):
        d = Diagram.straight()
        total = 0.0
        for move, _cls, cost, code in plan_from_straight(cat, rec["code"]):
            d = apply_move(d, parse_move(move)).state
            total += cost
            assert parse_code(code)[0] == d
        assert total == rec["cost"]


def test_stats_and_query(cat4):
    cat = open_catalogue(cat4)
    s = stats(cat)
    assert s["by_crossings"] == {"0": 1, "1": 8, "2": 120, "3": 2112, "4": 39840}
    assert s["total"] == 42081
    assert s["shadows_by_crossings"] == {str(n): c for n, c in enumerate(SHADOWS)}
    assert s["settings"]["max_crossings"] == 4 and s["builder"] == "fast"
    assert s["settings"]["moves"] == ["R_I+", "C_I+", "C_T+"]
    assert s["by_endpoints"]["I outer, T outer"] == sum(c << n for n, c in enumerate(A054993))
    assert {"0_1", "3_1", "m3_1", "4_1"} <= set(s["by_knot"])
    every = query(cat, knot="m3_1", limit=None)
    assert len(every) == s["by_knot"]["m3_1"]
    rows = query(cat, crossings=3, knot="m3_1", limit=None)
    assert rows == [r for r in every if r["crossings"] == 3] and rows
    rows = query(cat, crossings=2, i_face="outer", t_face="inner", limit=None)
    want = [r for r in query(cat, crossings=2, limit=None) if r["i_outer"] and not r["t_outer"]]
    assert rows == want and rows
    assert query(cat, knot="m3_1", i_face="inner") == []


def test_generic_settings_small(tmp_path):
    """Sphere and unoriented builds run on the generic path and shrink the plane counts."""
    counts = {}
    for surface in ("plane", "sphere"):
        for ends in ("oriented", "unoriented"):
            p = tmp_path / f"{surface}-{ends}.catalogue"
            build_catalogue(BuildSettings(2, surface, ends), p)
            cat = open_catalogue(p)
            counts[surface, ends] = stats(cat)["total"]
            for rec in iter_states(cat):  # every stored code reads back to itself
                assert get_state(cat, rec["code"])["code"] == rec["code"]
    assert counts["plane", "oriented"] == 129
    assert counts["sphere", "unoriented"] < counts["sphere", "oriented"] < 129
    assert counts["plane", "unoriented"] < 129


# -- storage safety --------------------------------------------------------------------------
def digest(p: Path) -> dict:
    return {f.name: f.read_bytes() for f in sorted(p.iterdir())}


@pytest.mark.xdist_group("subprocess-build")  # _producers_of looks at every build process
@pytest.mark.parametrize(
    "sig", [pytest.param(signal.SIGKILL, marks=pytest.mark.slow), signal.SIGINT]
)
def test_interrupted_build_leaves_previous_catalogue(tmp_path, sig):
    path = tmp_path / "cat.catalogue"
    build_catalogue(BuildSettings(1), path)
    before = digest(path)
    env = {**os.environ, "KNOTPLAN_CATALOG": str(path)}
    # A shell that starts jobs in the background hands them SIGINT ignored; the test needs the
    # default disposition (what a terminal's Ctrl-C meets).
    proc = subprocess.Popen(
        [sys.executable, "-m", "knotplan.cli", "build", "--max-crossings", "7", "--json"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    part = partial_path(path)
    deadline = time.time() + 60
    while time.time() < deadline and not (part / "states-05-00000.parquet").exists():
        time.sleep(0.05)
    assert proc.poll() is None, "build finished before it could be interrupted"
    assert "locked by pid" in lock_path(path).read_text()
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert digest(path) == before
    assert stats(open_catalogue(path))["total"] == 9
    build_catalogue(BuildSettings(2), path)  # a stale .partial and lock do not get in the way
    assert stats(open_catalogue(path))["total"] == 129
    assert not part.exists() and not lock_path(path).exists()


def test_one_writer_at_a_time(tmp_path):
    path = tmp_path / "c.catalogue"
    writer = CatalogueWriter(path, BuildSettings(1))
    try:
        with pytest.raises(CatalogueError, match="locked by pid"):
            build_catalogue(BuildSettings(1), path)
    finally:
        writer.abort()
    lock_path(path).write_text("locked by pid 999999999 on " + os.uname().nodename + "\n")
    build_catalogue(BuildSettings(1), path)  # a dead holder's lock is taken over
    assert stats(open_catalogue(path))["total"] == 9


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_damaged_and_foreign_catalogues(tmp_path, cat4):
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "catalogue.json").write_text("{not json")
    old = tmp_path / "old.sqlite"
    with sqlite3.connect(old) as c:
        c.execute("CREATE TABLE things(x)")
    truncated = _copy(cat4, tmp_path / "trunc")
    f = truncated / "states-04-00000.parquet"
    f.write_bytes(f.read_bytes()[:5000])
    missing_file = _copy(cat4, tmp_path / "nofile")
    (missing_file / "shadows-04-00000.parquet").unlink()
    for bad in (garbage, old, truncated, missing_file, tmp_path / "missing"):
        with pytest.raises(CatalogueError):
            stats(open_catalogue(bad))
    scrambled = _copy(cat4, tmp_path / "scrambled")  # same size, garbage inside
    f = scrambled / "states-04-00000.parquet"
    data = bytearray(f.read_bytes())
    data[len(data) // 4 : len(data) // 2] = bytes(len(data) // 2 - len(data) // 4)
    f.write_bytes(bytes(data))
    with pytest.raises(CatalogueError):
        cat = open_catalogue(scrambled)
        list(iter_states(cat))
        plan_from_straight(cat, query(cat, crossings=4, limit=1)[0]["code"])
    result = CliRunner().invoke(main, ["stats", "--catalog", str(garbage)])
    assert result.exit_code == 1
    assert result.output.strip().count("\n") == 0 and "not a knotplan catalogue" in result.output


def test_predecessor_loop_is_refused(tmp_path, cat4):
    """A stored predecessor chain is never trusted to end: a loop is a one-line error."""
    bad = _copy(cat4, tmp_path / "loop")
    f = bad / "states-03-00000.parquet"
    table = pq.read_table(f)
    first = table["id"][0].as_py()
    pred = table["pred"].to_pylist()
    pred[0] = first  # the first 3-crossing state is its own predecessor
    table = table.set_column(table.schema.get_field_index("pred"), "pred", pa.array(pred))
    pq.write_table(table, f)
    manifest = json.loads((bad / "catalogue.json").read_text())
    manifest["files"][f.name]["bytes"] = f.stat().st_size  # a consistent, hostile catalogue
    (bad / "catalogue.json").write_text(json.dumps(manifest))
    cat = open_catalogue(bad)
    code = query(cat, crossings=3, limit=1)[0]["code"]
    with pytest.raises(CatalogueError, match="loops"):
        plan_from_straight(cat, code)


# -- CLI -------------------------------------------------------------------------------------
def test_cli_build_stats_query_export(tmp_path):
    path = str(tmp_path / "c.catalogue")
    run = CliRunner().invoke
    r = run(main, ["build", "--max-crossings", "2", "--edges", "--catalog", path, "--json"])
    assert r.exit_code == 0, r.output
    r = run(main, ["stats", "--catalog", path, "--json"])
    s = json.loads(r.output)
    assert s["by_crossings"] == {"0": 1, "1": 8, "2": 120} and s["total"] == 129
    assert s["settings"]["edges"] is True and s["edges"] > 0
    assert run(main, ["stats", "--catalog", path]).exit_code == 0
    args = ["--crossings", "2", "--ends-outer", "--limit", "0", "--plan", "--json"]
    r = run(main, ["query", "--catalog", path, *args])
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
    db = tmp_path / "c.sqlite"
    r = run(main, ["export", "--catalog", path, "--format", "sqlite", "-o", str(db)])
    assert r.exit_code == 0, r.output
    with sqlite3.connect(db) as c:
        assert c.execute("SELECT COUNT(*) FROM states").fetchone()[0] == 129
        assert c.execute("SELECT COUNT(*) FROM edges").fetchone()[0] == s["edges"]
        row = c.execute("SELECT cost, knot FROM states WHERE code = 'po:::1'").fetchone()
        assert row == (0.0, "0_1")
    r = run(main, ["build", "--max-crossings", "1", "--moves", "R_X", "--catalog", path])
    assert r.exit_code == 1 and "unknown move kind" in r.output


def test_kernel_sphere_matches_reference(tmp_path):
    """The kernel on the sphere (no outer face, no t, every class 'in') equals the generic
    builder state by state through 3 crossings."""
    fast, slow = tmp_path / "fast.catalogue", tmp_path / "slow.catalogue"
    build_catalogue(BuildSettings(3, "sphere"), fast, builder="fast")
    build_catalogue(BuildSettings(3, "sphere"), slow, builder="generic")
    a, b = records(fast), records(slow)
    assert len(a) == 573 and a == b
    assert stats(open_catalogue(fast))["builder"] == "fast"
    cat = open_catalogue(fast)
    for code in list(a)[::25]:
        assert get_state(cat, code)["code"] == code


@settings(max_examples=150, deadline=None)
@given(sid=st.integers(0, 42080))
def test_any_state_round_trips(cat4, sid):
    """Any stored state: its derived code leads back to its id (the construction-tree lookup),
    its record describes the same diagram, and its plan replays to its cost."""
    from knotplan.catalogue.read import find_state, state_code

    cat = open_catalogue(cat4)
    code = state_code(cat, sid)
    assert find_state(cat, code) == sid
    rec = get_state(cat, code)
    d = parse_code(code)[0]
    assert rec["face_list"] == d.face_list_text() and rec["crossings"] == d.n
    state, total = Diagram.straight(), 0.0
    for move, _cls, cost, _code in plan_from_straight(cat, code):
        state = apply_move(state, parse_move(move)).state
        total += cost
    assert state == d and total == rec["cost"]


def test_forbidden_moves_leave_unreachable_states(tmp_path):
    """A cost table that forbids a class: states only it reaches have no cost and no plan, and
    query --plan still answers (the kernel and the generic builder agree)."""
    costs = tmp_path / "c.toml"
    costs.write_text('base = "paper-table1"\n[costs]\n"CR+(U,out)" = "forbidden"\n')
    run = CliRunner().invoke
    got = {}
    for builder in ("fast", "generic"):
        path = str(tmp_path / f"{builder}.catalogue")
        args = ["--max-crossings", "2", "--costs", str(costs), "--builder", builder]
        assert run(main, ["build", *args, "--catalog", path, "--json"]).exit_code == 0
        r = run(main, ["query", "--catalog", path, "--limit", "0", "--plan", "--json"])
        assert r.exit_code == 0, r.output
        rows = json.loads(r.output)["states"]
        got[builder] = {x["code"]: x["cost"] for x in rows}
        assert all((x["plan"] is None) == (x["cost"] is None) for x in rows)
        assert any(x["cost"] is None for x in rows)
        assert run(main, ["query", "--catalog", path, "--plan"]).exit_code == 0
    assert got["fast"] == got["generic"]


def test_build_bounds_are_refused_in_one_line(tmp_path):
    """Past MAX_BUILD_CROSSINGS (kernel), MAX_LEVEL_ARRAY_BUILD_CROSSINGS (unoriented kernel)
    or MAX_GENERIC_BUILD_CROSSINGS the build is refused before anything is written."""
    path = tmp_path / "c.catalogue"
    for args in (
        ["--max-crossings", "9"],
        ["--max-crossings", "8", "--ends", "unoriented"],
        ["--max-crossings", "8", "--moves", "R_I+,C_I+,C_T+,R_II+"],
        ["--max-crossings", "6", "--moves", "C_I+,C_T+,R_II+"],
    ):
        result = CliRunner().invoke(main, ["build", "--catalog", str(path), *args])
        assert result.exit_code == 1 and "above the limit" in result.output
        assert not path.exists()


def test_asymmetric_unoriented_move_sets_use_the_generic_builder(tmp_path):
    """Unoriented with C_I- but not C_T-: a state and its reversal cost differently, which the
    kernel's pairing cannot express, so the build runs on the generic builder."""
    path = tmp_path / "c.catalogue"
    out = build_catalogue(BuildSettings(2, ends="unoriented", moves=PAPER + ("C_I-",)), path)
    assert out["builder"] == "generic"
    with pytest.raises(CatalogueError, match="C_T-"):
        build_catalogue(BuildSettings(2, ends="unoriented", moves=PAPER + ("C_I-",)), path,
                        builder="fast")  # fmt: skip


PAPER = ("R_I+", "C_I+", "C_T+")


def sample(recs: dict, every: int = 5) -> dict:
    """Every ``every``-th record (plans are replayed on a sample in the default run)."""
    return dict(list(recs.items())[::every])


def replay_all(cat, recs: dict, surface: str, ends: str) -> list:
    """Replay every stored plan from straight on the model; each step's move must give the
    next stored state (as its representative) with the stored class, and the plan the stored
    cost. Returns every step taken."""
    from knotplan.core.canonical import canonical

    steps = []
    for code, rec in recs.items():
        d, total = Diagram.straight(surface), 0.0
        for move, cls, cost, step_code in plan_from_straight(cat, code):
            step = apply_move(d, parse_move(move))
            assert step.cost_class == cls
            d, total = canonical(step.state, surface, ends), total + cost
            assert d == parse_code(step_code)[0]
            steps.append(step)
        assert total == pytest.approx(rec[KEYS.index("cost")])
    return steps


@pytest.mark.parametrize("surface", ["plane", "sphere"])
def test_kernel_unoriented_matches_reference(tmp_path, surface):
    """The kernel's unoriented quotient equals the generic builder through 3 crossings: the
    same representatives, records, costs, knot types and edges; stored plans (a sample, mirrored
    moves included) replay to their states at their costs."""
    from knotplan.core.canonical import canonical

    fast, slow = tmp_path / "fast.catalogue", tmp_path / "slow.catalogue"
    for path, builder in ((fast, "fast"), (slow, "generic")):
        build_catalogue(BuildSettings(3, surface, "unoriented", edges=True), path, builder=builder)
    a, b = records(fast), records(slow)
    assert len(a) == {"plane": 1125, "sphere": 291}[surface] and a == b
    cat = open_catalogue(fast)
    assert stats(cat)["builder"] == "fast" and cat.mirror_offset < len(cat.moves)
    assert set(stored_edges(cat)) == set(stored_edges(open_catalogue(slow)))
    steps = replay_all(cat, sample(a), surface, "unoriented")
    assert any(st.state != canonical(st.state, surface, "unoriented") for st in steps)


SKEW = """name = "skew"
base = "paper-table1"
[costs]
"CR+(L,in)" = 50
"CR+(L,out)" = 60
"RM_I+(out)" = 40
"CR-(U,in)" = 0.5
"CR-(L,in)" = 0.5
"CR-(U,out)" = 0.5
"CR-(L,out)" = 0.5
"RM_I-(in)" = 0.25
"RM_I-(out)" = 0.25
"RM_II+(U,in)" = 1
"RM_II+(L,in)" = 1.5
"RM_II+(U,out)" = 2
"RM_II+(L,out)" = 2.5
"RM_II-" = 0.5
"RM_III" = 0.75
"""


def _slow(*values):
    return pytest.param(*values, marks=pytest.mark.slow)


@pytest.mark.parametrize(
    "surface,ends,moves",
    [
        # the plane sets (6-8 s each) run in the slow step, the sphere sets (2-3 s) by default
        _slow("plane", "oriented", ("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-")),
        _slow("plane", "unoriented", ("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-")),
        ("sphere", "oriented", ("R_I+", "C_I+", "C_T+", "C_I-")),
        _slow("plane", "oriented", ("R_I+", "C_I+", "C_T+", "R_II+", "R_II-", "R_III")),
        _slow("plane", "unoriented", ("R_I+", "C_I+", "C_T+", "R_II+", "R_III", "C_I-", "C_T-")),
        ("sphere", "unoriented", ("R_I+", "C_I+", "C_T+", "R_II+", "R_II-", "R_III")),
    ],
)
def test_kernel_other_move_sets_match_reference(tmp_path, surface, ends, moves):
    """With inverse and Reidemeister II/III moves cheaper than the paper's (a table where a
    cheapest path may go up and come down), the kernel equals the generic builder's Dijkstra
    through 3: records, costs, edges; stored plans (a sample) replay to their states at their
    costs."""
    from knotplan.planning.costs import load_costs

    (tmp_path / "skew.toml").write_text(SKEW)
    costs = load_costs(str(tmp_path / "skew.toml"))
    fast, slow = tmp_path / "fast.catalogue", tmp_path / "slow.catalogue"
    for path, builder in ((fast, "fast"), (slow, "generic")):
        settings_ = BuildSettings(3, surface, ends, moves, edges=True, costs=costs)
        build_catalogue(settings_, path, builder=builder)
    a, b = records(fast), records(slow)
    assert a == b
    cat = open_catalogue(fast)
    assert set(stored_edges(cat)) == set(stored_edges(open_catalogue(slow)))
    assert stats(cat)["builder"] == "fast"
    kinds = {st.move.kind for st in replay_all(cat, sample(a), surface, ends)}
    extra = set(moves) - {"R_I+", "C_I+", "C_T+"}
    if surface == "plane":  # cheapest plans use the other moves (on the sphere, fewer)
        assert kinds & extra


@pytest.mark.slow
@pytest.mark.parametrize("surface", ["plane", "sphere"])
@pytest.mark.parametrize("ends", ["oriented", "unoriented"])
def test_kernel_every_move_matches_reference_through_4(tmp_path, surface, ends):
    """Every move kind at once, through 4 crossings: kernel and generic builder agree state by
    state (in the plane 42,081 oriented / 21,105 unoriented states; the generic builder takes
    about 25 s there)."""
    from knotplan.planning.costs import load_costs

    (tmp_path / "skew.toml").write_text(SKEW)
    costs = load_costs(str(tmp_path / "skew.toml"))
    fast, slow = tmp_path / "fast.catalogue", tmp_path / "slow.catalogue"
    for path, builder in ((fast, "fast"), (slow, "generic")):
        build_catalogue(BuildSettings(4, surface, ends, ALL_KINDS, costs=costs), path,
                        builder=builder)  # fmt: skip
    a = records(fast)
    assert a == records(slow)
    if surface == "plane":
        assert len(a) == {"oriented": 42081, "unoriented": 21105}[ends]
    replay_all(open_catalogue(fast), sample(a, 50), surface, ends)
