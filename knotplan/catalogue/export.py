"""Exports of a catalogue: GraphML (networkx), JSON lines, CSV, and SQLite for sqlite-utils /
datasette users. Every state is written with its derived fields (code, P-data, Face List ...)."""

from __future__ import annotations

import csv
import json
import sqlite3
from pathlib import Path

from knotplan.catalogue.read import STATE_COLS, iter_edges, iter_states
from knotplan.catalogue.store import Catalogue
from knotplan.errors import CatalogueError

FORMATS = ("graphml", "json", "csv", "sqlite")


def _graphml(cat: Catalogue, out, edges: bool) -> dict:
    import networkx as nx

    g = nx.MultiDiGraph()  # two moves may join the same pair of states
    n_states = n_edges = 0
    for rec in iter_states(cat):
        g.add_node(rec["code"], **{k: v for k, v in rec.items() if k != "code" and v is not None})
        n_states += 1
    if edges:
        for e in iter_edges(cat):
            g.add_edge(e.src, e.dst, key=e.move, move=e.move, cost_class=e.cost_class, cost=e.cost)
            n_edges += 1
    nx.write_graphml(g, out)
    return {"states": n_states, "edges": n_edges}


def _jsonl(cat: Catalogue, out, edges: bool) -> dict:
    n_states = n_edges = 0
    for rec in iter_states(cat):
        out.write(json.dumps({"type": "state", **rec}) + "\n")
        n_states += 1
    if edges:
        for e in iter_edges(cat):
            rec = {"type": "edge", "src": e.src, "dst": e.dst, "move": e.move}
            out.write(json.dumps({**rec, "class": e.cost_class, "cost": e.cost}) + "\n")
            n_edges += 1
    return {"states": n_states, "edges": n_edges}


def _csv(cat: Catalogue, out, edges: bool) -> dict:
    w = csv.writer(out, lineterminator="\n")
    w.writerow(STATE_COLS)
    n_states = n_edges = 0
    for rec in iter_states(cat):
        w.writerow(["" if rec[c] is None else rec[c] for c in STATE_COLS])
        n_states += 1
    if edges:
        out.write("\n")
        w.writerow(("src", "dst", "move", "class", "cost"))
        for e in iter_edges(cat):
            w.writerow((e.src, e.dst, e.move, e.cost_class, e.cost))
            n_edges += 1
    return {"states": n_states, "edges": n_edges}


def export_sqlite(cat: Catalogue, path: str | Path, edges: bool) -> dict:
    """A self-contained SQLite file: ``states`` (one row per state, every derived column) and
    ``edges`` (codes), for sqlite-utils / datasette. Written beside and renamed into place."""
    from knotplan.files import atomic_path

    with atomic_path(path, [cat.path]) as tmp:
        tmp.unlink()  # sqlite3 starts a fresh file
        conn = sqlite3.connect(tmp)
        try:
            counts = _fill_sqlite(cat, conn, edges)
            conn.commit()
        finally:
            conn.close()
    return counts


def _fill_sqlite(cat: Catalogue, conn: sqlite3.Connection, edges: bool) -> dict:
    cols = ", ".join(f"{c} {'REAL' if c == 'cost' else 'TEXT'}" for c in STATE_COLS)
    conn.execute(f"CREATE TABLE states({cols})")
    conn.execute("CREATE TABLE edges(src TEXT, dst TEXT, move TEXT, class TEXT, cost REAL)")
    marks = ",".join("?" * len(STATE_COLS))
    rows = ([rec[c] for c in STATE_COLS] for rec in iter_states(cat))
    conn.executemany(f"INSERT INTO states VALUES ({marks})", rows)
    if edges:
        conn.executemany(
            "INSERT INTO edges VALUES (?,?,?,?,?)",
            ((e.src, e.dst, e.move, e.cost_class, e.cost) for e in iter_edges(cat)),
        )
    conn.execute("CREATE UNIQUE INDEX states_code ON states(code)")
    conn.execute("CREATE INDEX states_knot ON states(knot)")
    count = conn.execute
    return {
        "states": count("SELECT COUNT(*) FROM states").fetchone()[0],
        "edges": count("SELECT COUNT(*) FROM edges").fetchone()[0],
    }


def export(cat: Catalogue, fmt: str, out, edges: bool = True) -> dict:
    """Write the catalogue to ``out`` (a text stream; a binary stream for ``graphml``; a path for
    ``sqlite``). Returns counts."""
    writers = {"graphml": _graphml, "json": _jsonl, "csv": _csv, "sqlite": export_sqlite}
    if fmt not in writers:
        raise CatalogueError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return writers[fmt](cat, out, edges)
