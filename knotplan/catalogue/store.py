"""The state catalogue: every state up to N crossings in one SQLite file, with plans from straight.

A build walks the state graph breadth-first from the straight string over a set of move kinds
(the paper's increasing moves ``R_I+``, ``C_I+``, ``C_T+`` by default), deduplicates by canonical
code and stores, per state, its code, P-data, Face List, endpoint faces, the minimum cost from the
straight string with the predecessor move (so a plan from straight is a lookup) and, where the
string can be closed without crossing itself, the knot type of the closure. The schema and the
interruption behaviour are documented in ``docs/catalogue.md``.

Plane oriented builds over the paper's moves use the fast shadow builder in
:mod:`knotplan.catalogue.enumerate`; every other setting uses the generic breadth-first
builder here.
Opening is explicit (:func:`open_catalogue`); nothing touches the disk at import.
"""

from __future__ import annotations

import heapq
import json
import os
import sqlite3
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from knotplan.core.canonical import ENDS, SURFACES, canonical, canonical_code
from knotplan.core.diagram import Diagram
from knotplan.core.moves import ALL_KINDS, PAPER_MOVES, Step, apply_move, candidate_moves
from knotplan.core.notation import format_code, parse_code, pdata_text
from knotplan.errors import CatalogueError, MoveError
from knotplan.planning.costs import CostModel, load_costs

SCHEMA_VERSION = 1
APPLICATION = "knotplan-catalogue"
ENV_VAR = "KNOTPLAN_CATALOG"
DEFAULT_FILE = "knotplan.sqlite"
_SQLITE_MAGIC = b"SQLite format 3\x00"

#: progress(phase, done, total, states_so_far): called often during a build.
Progress = Callable[[str, int, int, int], None]

_SCHEMA = """
CREATE TABLE schema_version(version INTEGER NOT NULL);
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE shadows(
    id INTEGER PRIMARY KEY, crossings INTEGER NOT NULL, gauss TEXT NOT NULL,
    face_list TEXT NOT NULL, i_face INTEGER NOT NULL, i_outer INTEGER NOT NULL,
    t_face INTEGER NOT NULL, t_outer INTEGER NOT NULL);
CREATE TABLE states(
    id INTEGER PRIMARY KEY, code TEXT NOT NULL, shadow INTEGER NOT NULL,
    crossings INTEGER NOT NULL, pdata TEXT NOT NULL, cost REAL, pred INTEGER,
    pred_move TEXT, pred_class TEXT, knot TEXT);
CREATE TABLE edges(src INTEGER NOT NULL, dst INTEGER NOT NULL, move TEXT NOT NULL,
    class TEXT NOT NULL, cost REAL NOT NULL);
CREATE VIEW state_info AS
    SELECT s.id, s.code, s.crossings, s.pdata, sh.face_list, sh.gauss,
           sh.i_face, sh.i_outer, sh.t_face, sh.t_outer, s.cost,
           p.code AS pred_code, s.pred_move, s.pred_class, s.knot
    FROM states s JOIN shadows sh ON sh.id = s.shadow LEFT JOIN states p ON p.id = s.pred;
CREATE VIEW edge_info AS
    SELECT a.code AS src, b.code AS dst, e.move, e.class, e.cost
    FROM edges e JOIN states a ON a.id = e.src JOIN states b ON b.id = e.dst;
"""

_INDEXES = """
CREATE UNIQUE INDEX states_code ON states(code);
CREATE INDEX states_crossings ON states(crossings);
CREATE INDEX states_knot ON states(knot) WHERE knot IS NOT NULL;
CREATE INDEX states_shadow ON states(shadow);
CREATE INDEX edges_src ON edges(src);
CREATE INDEX edges_dst ON edges(dst);
"""


@dataclass(frozen=True)
class BuildSettings:
    """What a catalogue holds: crossing bound, surface, ends, move kinds, edges, cost model."""

    max_crossings: int
    surface: str = "plane"
    ends: str = "oriented"
    moves: tuple[str, ...] = PAPER_MOVES
    edges: bool = False
    costs: CostModel = field(default_factory=load_costs)

    def check(self) -> None:
        if self.max_crossings < 0:
            raise CatalogueError(f"--max-crossings must be >= 0, got {self.max_crossings}")
        if self.surface not in SURFACES:
            raise CatalogueError(f"surface must be plane or sphere, got {self.surface!r}")
        if self.ends not in ENDS:
            raise CatalogueError(f"ends must be oriented or unoriented, got {self.ends!r}")
        bad = [k for k in self.moves if k not in ALL_KINDS]
        if bad or not self.moves:
            raise CatalogueError(
                f"unknown move kind {bad[0]!r} (known: {', '.join(ALL_KINDS)})"
                if bad
                else "no move kinds given"
            )

    @property
    def fast(self) -> bool:
        """True if the fast shadow builder applies (plane, oriented, the paper's moves)."""
        return (self.surface, self.ends) == ("plane", "oriented") and set(self.moves) == set(
            PAPER_MOVES
        )

    def as_json(self) -> dict:
        return {
            "max_crossings": self.max_crossings,
            "surface": self.surface,
            "ends": self.ends,
            "moves": list(self.moves),
            "edges": self.edges,
            "cost_model": self.costs.name,
            "costs": self.costs.as_dict(),
        }


def settings_from_json(obj: dict) -> BuildSettings:
    """Inverse of :meth:`BuildSettings.as_json`."""
    costs = CostModel(obj["cost_model"], tuple((k, float(v)) for k, v in obj["costs"].items()))
    return BuildSettings(
        int(obj["max_crossings"]),
        obj["surface"],
        obj["ends"],
        tuple(obj["moves"]),
        bool(obj["edges"]),
        costs,
    )


@dataclass(frozen=True)
class Edge:
    """One move between catalogue states."""

    src: str
    dst: str
    move: str
    cost_class: str
    cost: float


# -- paths and opening -----------------------------------------------------------------------------
def default_catalogue_path() -> Path:
    """``$KNOTPLAN_CATALOG`` if set, else ``./knotplan.sqlite``."""
    return Path(os.environ.get(ENV_VAR) or DEFAULT_FILE)


def partial_path(path: str | Path) -> Path:
    """Where a build writes before it atomically replaces ``path``."""
    p = Path(path)
    return p.with_name(p.name + ".partial")


def open_catalogue(path: str | Path | None = None) -> sqlite3.Connection:
    """Open a catalogue read-only; raise :class:`CatalogueError` if it is missing or not one."""
    p = Path(path) if path is not None else default_catalogue_path()
    if not p.is_file():
        raise CatalogueError(
            f"no catalogue at {p} (build one with: knotplan build --max-crossings 4)"
        )
    try:
        with p.open("rb") as fh:
            head = fh.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise CatalogueError(f"cannot read catalogue {p}: {exc.strerror}") from None
    if head != _SQLITE_MAGIC:
        raise CatalogueError(f"{p} is not a knotplan catalogue (not an SQLite file)")
    try:
        conn = sqlite3.connect(f"file:{p.resolve()}?mode=ro", uri=True)
        rows = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        version = conn.execute("SELECT version FROM schema_version").fetchone()
        conn.execute("SELECT id, code FROM states LIMIT 1").fetchall()
    except sqlite3.DatabaseError as exc:
        raise CatalogueError(f"{p} is not a usable knotplan catalogue ({exc})") from None
    if rows.get("application") != json.dumps(APPLICATION):
        conn.close()
        raise CatalogueError(f"{p} is an SQLite file but not a knotplan catalogue")
    if version is None or version[0] != SCHEMA_VERSION:
        conn.close()
        raise CatalogueError(
            f"{p} has catalogue schema {version[0] if version else '?'}, this knotplan reads "
            f"{SCHEMA_VERSION}; rebuild it with knotplan build"
        )
    return conn


def _guard(conn: sqlite3.Connection, sql: str, args: Iterable = ()) -> list[tuple]:
    """Run a query; a damaged file becomes a one-line :class:`CatalogueError`."""
    try:
        return conn.execute(sql, tuple(args)).fetchall()
    except sqlite3.DatabaseError as exc:
        raise CatalogueError(f"catalogue is damaged or unreadable ({exc})") from None


def meta(conn: sqlite3.Connection) -> dict:
    """The meta table, values decoded from JSON."""
    return {k: json.loads(v) for k, v in _guard(conn, "SELECT key, value FROM meta")}


def settings_of(conn: sqlite3.Connection) -> BuildSettings:
    return settings_from_json(meta(conn)["settings"])


# -- writing ---------------------------------------------------------------------------------------
class CatalogueWriter:
    """Loads one catalogue into a fresh ``.partial`` file; :meth:`commit` moves it into place."""

    def __init__(self, path: str | Path, settings: BuildSettings) -> None:
        self.path = Path(path)
        self.tmp = partial_path(self.path)
        for stale in (self.tmp, Path(f"{self.tmp}-wal"), Path(f"{self.tmp}-shm")):
            stale.unlink(missing_ok=True)
        self.settings = settings
        self.conn = sqlite3.connect(self.tmp, isolation_level=None)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=OFF")
        self.conn.execute("PRAGMA cache_size=-200000")
        self.conn.executescript(_SCHEMA)
        self.conn.execute("INSERT INTO schema_version VALUES (?)", (SCHEMA_VERSION,))
        self.started = time.time()

    def _many(self, sql: str, rows: Iterable[tuple]) -> None:
        self.conn.execute("BEGIN")
        self.conn.executemany(sql, rows)
        self.conn.execute("COMMIT")

    def add_shadows(self, rows: Iterable[tuple]) -> None:
        """Rows (id, crossings, gauss, face_list, i_face, i_outer, t_face, t_outer)."""
        self._many("INSERT INTO shadows VALUES (?,?,?,?,?,?,?,?)", rows)

    def add_states(self, rows: Iterable[tuple]) -> None:
        """Rows (id, code, shadow, crossings, pdata, cost, pred, pred_move, pred_class, knot)."""
        self._many("INSERT INTO states VALUES (?,?,?,?,?,?,?,?,?,?)", rows)

    def add_edges(self, rows: Iterable[tuple]) -> None:
        """Rows (src id, dst id, move, class, cost)."""
        self._many("INSERT INTO edges VALUES (?,?,?,?,?)", rows)

    def commit(self, extra: dict | None = None) -> Path:
        """Index, record the settings, checkpoint and atomically replace the target file."""
        self.conn.executescript(_INDEXES)
        info = {
            "application": APPLICATION,
            "settings": self.settings.as_json(),
            "builder": "fast" if self.settings.fast else "generic",
            "built_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "build_seconds": round(time.time() - self.started, 3),
            **(extra or {}),
        }
        self._many("INSERT INTO meta VALUES (?,?)", [(k, json.dumps(v)) for k, v in info.items()])
        self.conn.execute("PRAGMA journal_mode=DELETE")  # fold the WAL in: one self-contained file
        self.conn.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file (an interrupted build leaves the previous catalogue as it was)."""
        self.conn.close()
        for f in (self.tmp, Path(f"{self.tmp}-wal"), Path(f"{self.tmp}-shm")):
            f.unlink(missing_ok=True)


# -- per-state data shared by both builders --------------------------------------------------------
def closable(d: Diagram) -> bool:
    """True if the ends can be joined without new crossings: both in the outer face (plane) or in
    one face (sphere). Only then is the closure's knot type recorded."""
    if d.outer is None:
        return d.endpoint_face("I") == d.endpoint_face("T")
    return d.endpoint_in_outer("I") and d.endpoint_in_outer("T")


def knot_name(d: Diagram) -> str:
    """Knot type of the closure with chirality (``m3_1`` is the left trefoil), or ``unknown``."""
    from knotplan.knots.invariants import knot_type

    k = knot_type(d.word, d.over, d.signs)
    return k.name if k is not None else "unknown"


def shadow_row(sid: int, d: Diagram) -> tuple:
    """The shadows-table row of ``d``'s shadow (everything that does not depend on over/under)."""
    return (
        sid,
        d.n,
        d.gauss_word(),
        d.face_list_text(),
        d.endpoint_face("I") + 1,
        int(d.endpoint_in_outer("I")),
        d.endpoint_face("T") + 1,
        int(d.endpoint_in_outer("T")),
    )


#: How many crossings each move kind adds.
DELTA = {
    "R_I+": 1,
    "C_I+": 1,
    "C_T+": 1,
    "R_II+": 2,
    "R_I-": -1,
    "C_I-": -1,
    "C_T-": -1,
    "R_II-": -2,
    "R_III": 0,
}


def _steps_within(d: Diagram, kinds: Iterable[str], max_crossings: int) -> Iterator[Step]:
    """Legal steps of the given kinds whose result has at most ``max_crossings`` crossings."""
    room = [k for k in kinds if d.n + DELTA[k] <= max_crossings]
    for m in candidate_moves(d, room):
        try:
            yield apply_move(d, m)
        except MoveError:  # pragma: no cover - candidate_moves only yields legal moves
            continue


# -- the generic builder ---------------------------------------------------------------------------
def _explore(settings: BuildSettings, progress: Progress | None):
    """Breadth-first search from straight: (reps, codes, edges as (src, dst, move, class))."""
    start = canonical(Diagram.straight(settings.surface), settings.surface, settings.ends)
    reps = [start]
    index = {format_code(start, settings.ends): 0}
    edges: list[tuple[int, int, str, str]] = []
    queue = deque([0])
    done = 0
    while queue:
        i = queue.popleft()
        for st in _steps_within(reps[i], settings.moves, settings.max_crossings):
            rep = canonical(st.state, settings.surface, settings.ends)
            code = format_code(rep, settings.ends)
            j = index.get(code)
            if j is None:
                j = index[code] = len(reps)
                reps.append(rep)
                queue.append(j)
            edges.append((i, j, str(st.move), st.cost_class))
        done += 1
        if progress and done % 200 == 0:
            progress("explore", done, len(reps), len(reps))
    return reps, list(index), edges


def _dijkstra(n: int, edges: list[tuple[int, int, str, str]], cost: CostModel):
    out: list[list[int]] = [[] for _ in range(n)]
    for e, (src, _dst, _m, _c) in enumerate(edges):
        out[src].append(e)
    dist = [float("inf")] * n
    pred = [-1] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        du, u = heapq.heappop(heap)
        if du > dist[u]:
            continue
        for e in out[u]:
            v = edges[e][1]
            nd = du + cost(edges[e][3])
            if nd < dist[v]:
                dist[v], pred[v] = nd, e
                heapq.heappush(heap, (nd, v))
    return dist, pred


def build_generic(
    settings: BuildSettings, writer: CatalogueWriter, progress: Progress | None = None
) -> dict:
    """Plain BFS + Dijkstra over any settings; the reference the fast builder is checked against."""
    reps, codes, edges = _explore(settings, progress)
    dist, pred = _dijkstra(len(reps), edges, settings.costs)
    order = sorted(range(len(reps)), key=lambda i: (reps[i].n, codes[i]))
    new_id = {old: k for k, old in enumerate(order)}
    shadow_ids: dict[tuple, int] = {}
    shadows, states = [], []
    for k, i in enumerate(order):
        d = reps[i]
        key = (d.word, d.eps, d.outer)
        if key not in shadow_ids:
            shadow_ids[key] = len(shadow_ids)
            shadows.append(shadow_row(shadow_ids[key], d))
        e = pred[i]
        p_id, p_move, p_class = (
            (new_id[edges[e][0]], edges[e][2], edges[e][3]) if e >= 0 else (None, None, None)
        )
        states.append(
            (
                k,
                codes[i],
                shadow_ids[key],
                d.n,
                pdata_text(d),
                dist[i] if dist[i] != float("inf") else None,
                p_id,
                p_move,
                p_class,
                knot_name(d) if closable(d) else None,
            )
        )
        if progress and k % 500 == 0:
            progress("store", k, len(order), len(order))
    writer.add_shadows(shadows)
    writer.add_states(states)
    if settings.edges:
        cost = settings.costs
        writer.add_edges((new_id[s], new_id[t], m, c, cost(c)) for s, t, m, c in edges)
    return {"states": len(reps), "shadows": len(shadows), "edges": len(edges)}


def build_catalogue(
    settings: BuildSettings,
    path: str | Path | None = None,
    progress: Progress | None = None,
    builder: str = "auto",
) -> dict:
    """Build a catalogue into ``path`` (default :func:`default_catalogue_path`); return a summary.

    ``builder`` is ``auto`` (fast where it applies), ``fast`` or ``generic``. The file appears
    only when the build completes: until then it is ``PATH.partial`` and ``PATH`` is untouched.
    """
    settings.check()
    target = Path(path) if path is not None else default_catalogue_path()
    use_fast = settings.fast if builder == "auto" else builder == "fast"
    if use_fast and not settings.fast:
        raise CatalogueError(
            "the fast builder needs --surface plane --ends oriented and the paper's moves"
        )
    writer = CatalogueWriter(target, settings)
    t0 = time.perf_counter()
    try:
        if use_fast:
            from knotplan.catalogue.enumerate import build_fast

            summary = build_fast(settings, writer, progress)
        else:
            summary = build_generic(settings, writer, progress)
        summary = {**summary, "builder": "fast" if use_fast else "generic"}
        writer.commit({"summary": summary})
    except BaseException:
        writer.abort()
        raise
    return {**summary, "path": str(target), "seconds": round(time.perf_counter() - t0, 3)}


# -- reading ---------------------------------------------------------------------------------------
_STATE_COLS = (
    "code",
    "crossings",
    "pdata",
    "face_list",
    "gauss",
    "i_face",
    "i_outer",
    "t_face",
    "t_outer",
    "cost",
    "pred_code",
    "pred_move",
    "pred_class",
    "knot",
)


def _state_dict(row: tuple) -> dict:
    rec = dict(zip(_STATE_COLS, row, strict=True))
    for end in ("i", "t"):
        rec[f"{end}_outer"] = bool(rec[f"{end}_outer"])
    return rec


def _lookup_code(conn: sqlite3.Connection, code: str) -> str:
    """The canonical code of ``code`` under the catalogue's settings."""
    s = settings_of(conn)
    d, _ = parse_code(code)
    if s.surface == "sphere" and d.outer is not None:
        d = d.on_sphere()
    return canonical_code(d, s.surface, s.ends)


def get_state(conn: sqlite3.Connection, code: str) -> dict:
    """One state's record; :class:`CatalogueError` if the catalogue does not hold it."""
    key = _lookup_code(conn, code)
    rows = _guard(conn, f"SELECT {', '.join(_STATE_COLS)} FROM state_info WHERE code = ?", [key])
    if not rows:
        n = settings_of(conn).max_crossings
        raise CatalogueError(f"state {key} is not in the catalogue (built to {n} crossings)")
    return _state_dict(rows[0])


def plan_from_straight(conn: sqlite3.Connection, code: str) -> list[tuple[str, str, float, str]]:
    """Cheapest plan from straight to ``code``: (move, class, cost, resulting code) per step."""
    costs = settings_of(conn).costs
    rec = get_state(conn, code)
    plan = []
    while rec["pred_code"] is not None:
        plan.append((rec["pred_move"], rec["pred_class"], costs(rec["pred_class"]), rec["code"]))
        rec = get_state(conn, rec["pred_code"])
    if rec["crossings"] and rec["cost"] is None:  # pragma: no cover - unreachable states
        raise CatalogueError(f"state {code} is not reachable from straight with these moves")
    return plan[::-1]


def edges_of(conn: sqlite3.Connection, code: str) -> list[Edge]:
    """Outgoing edges of a state, generated on demand from the catalogue's settings."""
    s = settings_of(conn)
    src = get_state(conn, code)["code"]
    d, _ = parse_code(src)
    out = []
    for st in _steps_within(d, s.moves, s.max_crossings):
        dst = canonical_code(st.state, s.surface, s.ends)
        out.append(Edge(src, dst, str(st.move), st.cost_class, s.costs(st.cost_class)))
    return out


def stored_edges(conn: sqlite3.Connection, code: str | None = None) -> list[Edge]:
    """Edges stored by ``build --edges`` (all, or those leaving ``code``)."""
    if code is None:
        rows = _guard(conn, "SELECT src, dst, move, class, cost FROM edge_info")
    else:
        key = _lookup_code(conn, code)
        rows = _guard(
            conn, "SELECT src, dst, move, class, cost FROM edge_info WHERE src = ?", [key]
        )
    return [Edge(*r) for r in rows]


def has_stored_edges(conn: sqlite3.Connection) -> bool:
    return bool(settings_of(conn).edges)


def stats(conn: sqlite3.Connection) -> dict:
    """Counts by crossings, knot type and endpoint faces, plus the build settings."""
    by_n = {
        str(n): c
        for n, c in _guard(
            conn, "SELECT crossings, COUNT(*) FROM states GROUP BY crossings ORDER BY crossings"
        )
    }
    by_knot = {
        k: c
        for k, c in _guard(
            conn,
            "SELECT knot, COUNT(*) FROM states WHERE knot IS NOT NULL GROUP BY knot "
            "ORDER BY COUNT(*) DESC, knot",
        )
    }
    by_ends: dict[str, int] = {}
    for io, to, c in _guard(
        conn,
        "SELECT sh.i_outer, sh.t_outer, COUNT(*) FROM states s JOIN shadows sh "
        "ON sh.id = s.shadow GROUP BY sh.i_outer, sh.t_outer",
    ):
        by_ends[f"I {'outer' if io else 'inner'}, T {'outer' if to else 'inner'}"] = c
    shadows = {
        str(n): c
        for n, c in _guard(
            conn, "SELECT crossings, COUNT(*) FROM shadows GROUP BY crossings ORDER BY crossings"
        )
    }
    info = meta(conn)
    return {
        "by_crossings": by_n,
        "total": sum(by_n.values()),
        "by_knot": by_knot,
        "by_endpoints": by_ends,
        "shadows_by_crossings": shadows,
        "edges": _guard(conn, "SELECT COUNT(*) FROM edges")[0][0],
        "settings": info["settings"],
        "builder": info.get("builder"),
        "built_at": info.get("built_at"),
        "build_seconds": info.get("build_seconds"),
    }


def query(
    conn: sqlite3.Connection,
    crossings: int | None = None,
    knot: str | None = None,
    i_face: str | None = None,
    t_face: str | None = None,
    limit: int | None = 20,
) -> list[dict]:
    """States matching every given filter (``i_face``/``t_face``: ``inner`` or ``outer``)."""
    where, args = [], []
    if crossings is not None:
        where.append("crossings = ?")
        args.append(crossings)
    if knot is not None:
        where.append("knot = ?")
        args.append(knot)
    for col, val in (("i_outer", i_face), ("t_outer", t_face)):
        if val is not None:
            if val not in ("inner", "outer"):
                raise CatalogueError(f"endpoint face must be inner or outer, got {val!r}")
            where.append(f"{col} = ?")
            args.append(int(val == "outer"))
    sql = f"SELECT {', '.join(_STATE_COLS)} FROM state_info"
    if where:
        sql += " WHERE " + " AND ".join(where)
    sql += " ORDER BY id"
    if limit is not None:
        sql += f" LIMIT {int(limit)}"
    return [_state_dict(r) for r in _guard(conn, sql, args)]


def iter_states(conn: sqlite3.Connection, batch: int = 10000) -> Iterator[dict]:
    """Every state record in id order."""
    last = -1
    while True:
        rows = _guard(
            conn,
            f"SELECT id, {', '.join(_STATE_COLS)} FROM state_info WHERE id > ? "
            f"ORDER BY id LIMIT {batch}",
            [last],
        )
        if not rows:
            return
        for r in rows:
            yield _state_dict(r[1:])
        last = rows[-1][0]


def iter_edges(conn: sqlite3.Connection) -> Iterator[Edge]:
    """All edges: stored ones if the build kept them, else generated on demand (slow)."""
    if has_stored_edges(conn):
        yield from stored_edges(conn)
        return
    for rec in iter_states(conn):
        yield from edges_of(conn, rec["code"])


def export(conn: sqlite3.Connection, fmt: str, out, edges: bool = True) -> dict:
    """Write the catalogue to the text stream / path ``out``: ``graphml``, ``json`` lines or
    ``csv`` (states, then an empty line and the edges). Returns counts."""
    import csv

    n_states = n_edges = 0
    if fmt == "graphml":
        import networkx as nx

        g = nx.MultiDiGraph()  # two moves may join the same pair of states
        for rec in iter_states(conn):
            attrs = {k: v for k, v in rec.items() if k != "code" and v is not None}
            g.add_node(rec["code"], **attrs)
            n_states += 1
        if edges:
            for e in iter_edges(conn):
                g.add_edge(
                    e.src, e.dst, key=e.move, move=e.move, cost_class=e.cost_class, cost=e.cost
                )
                n_edges += 1
        nx.write_graphml(g, out)
    elif fmt == "json":
        for rec in iter_states(conn):
            out.write(json.dumps({"type": "state", **rec}) + "\n")
            n_states += 1
        if edges:
            for e in iter_edges(conn):
                out.write(
                    json.dumps(
                        {
                            "type": "edge",
                            "src": e.src,
                            "dst": e.dst,
                            "move": e.move,
                            "class": e.cost_class,
                            "cost": e.cost,
                        }
                    )
                    + "\n"
                )
                n_edges += 1
    elif fmt == "csv":
        w = csv.writer(out, lineterminator="\n")
        w.writerow(_STATE_COLS)
        for rec in iter_states(conn):
            w.writerow(["" if rec[c] is None else rec[c] for c in _STATE_COLS])
            n_states += 1
        if edges:
            out.write("\n")
            w.writerow(("src", "dst", "move", "class", "cost"))
            for e in iter_edges(conn):
                w.writerow((e.src, e.dst, e.move, e.cost_class, e.cost))
                n_edges += 1
    else:
        raise CatalogueError(f"export format must be graphml, json or csv, got {fmt!r}")
    return {"states": n_states, "edges": n_edges}
