"""Answers from an open catalogue: state records, plans from straight, stats, queries, exports.

Everything a state has beyond its stored columns (code, P-data, Face List, Gauss word, endpoint
faces, the predecessor's code, the move text and class) is derived here from its shadow row and
mask. Stored predecessor links are followed with a step bound and a visited set, so a damaged or
hostile file cannot loop.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass

from knotplan.catalogue.store import (
    Catalogue,
    eps_bytes,
    eps_from_bytes,
    guard,
    word_bytes,
)
from knotplan.core.canonical import canonical
from knotplan.core.diagram import Diagram, mask_of, over_of_mask
from knotplan.core.moves import Move, apply_move, candidate_moves, mirror_move
from knotplan.core.notation import format_code, parse_code, parse_move, pdata_text
from knotplan.errors import CatalogueError

STATE_COLS = (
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


@dataclass(frozen=True)
class Edge:
    """One move between catalogue states."""

    src: str
    dst: str
    move: str
    cost_class: str
    cost: float


def shadow_diagram(sh: dict, mask: int) -> Diagram:
    """The state ``mask`` of a stored shadow row."""
    word = tuple(bytes(sh["word"]))
    outer = int(sh["outer"])
    return Diagram(
        word,
        over_of_mask(word, mask),
        eps_from_bytes(bytes(sh["eps"])),
        outer if outer >= 0 else None,
    )


def state_diagram(cat: Catalogue, state_id: int) -> tuple[Diagram, dict]:
    st = cat.state(state_id)
    sh = cat.shadow(int(st["shadow"]))
    return shadow_diagram(sh, int(st["mask"])), st


def state_code(cat: Catalogue, state_id: int) -> str:
    """The code of state ``state_id`` (remembered: plans, edges and exports ask repeatedly)."""
    code = cat.code_cache.get(state_id)
    if code is None:
        d, _st = state_diagram(cat, state_id)
        code = format_code(d, cat.settings.ends)
        if len(cat.code_cache) > 200_000:
            cat.code_cache.clear()
        cat.code_cache[state_id] = code
    return code


def _move(cat: Catalogue, index: int) -> tuple[str | None, str | None]:
    if index < 0:
        return None, None
    if index >= len(cat.moves):
        raise CatalogueError(f"catalogue {cat.path} is damaged (move {index} not in the manifest)")
    return cat.moves[index]


def _pred_move(cat: Catalogue, index: int, pred: Diagram) -> tuple[str | None, str | None]:
    """Text and class of the stored move that leads from ``pred`` (a stored state) to a state.

    In an unoriented kernel catalogue a move id past ``mirror_offset`` was made on ``pred``
    traced from its other end; it is given here as the same motion on ``pred`` as stored."""
    if index < cat.mirror_offset:
        return _move(cat, index)
    text, cls = _move(cat, index - cat.mirror_offset)
    return str(mirror_move(pred.reversed(), parse_move(text))), cls


def _knot(cat: Catalogue, index: int) -> str | None:
    if index < 0:
        return None
    if index >= len(cat.knots):
        raise CatalogueError(f"catalogue {cat.path} is damaged (knot {index} not in the manifest)")
    return cat.knots[index]


def state_record(cat: Catalogue, state_id: int) -> dict:
    """Everything about one state, derived from its row and its shadow's."""
    d, st = state_diagram(cat, state_id)
    pred = int(st["pred"])
    move, cls = _move(cat, int(st["move"]))
    if pred >= 0 and int(st["move"]) >= cat.mirror_offset:
        move, cls = _pred_move(cat, int(st["move"]), state_diagram(cat, pred)[0])
    cost = float(st["cost"])
    return {
        "code": format_code(d, cat.settings.ends),
        "crossings": d.n,
        "pdata": pdata_text(d),
        "face_list": d.face_list_text(),
        "gauss": d.gauss_word(),
        "i_face": d.endpoint_face("I") + 1,
        "i_outer": d.endpoint_in_outer("I"),
        "t_face": d.endpoint_face("T") + 1,
        "t_outer": d.endpoint_in_outer("T"),
        "cost": None if math.isinf(cost) or math.isnan(cost) else cost,
        "pred_code": state_code(cat, pred) if pred >= 0 else None,
        "pred_move": move,
        "pred_class": cls,
        "knot": _knot(cat, int(st["knot"])),
    }


def find_state(cat: Catalogue, code: str) -> int:
    """The id of a state given by its code (any code of it under the catalogue's settings)."""
    s = cat.settings
    d, _ = parse_code(code)
    if s.surface == "sphere" and d.outer is not None:
        d = d.on_sphere()
    if (d.outer is None) != (s.surface == "sphere"):
        raise CatalogueError(f"state {code} is not on the catalogue's surface ({s.surface})")
    rep = canonical(d, s.surface, s.ends)
    missing = CatalogueError(
        f"state {format_code(rep, s.ends)} is not in the catalogue (built to {s.max_crossings} "
        "crossings)"
    )
    if rep.n > s.max_crossings:
        raise missing
    mask = mask_of(rep.word, rep.over)
    if cat.tree_files:
        sid = _tree_shadow(cat, rep)
        if sid is None:
            raise missing
        return int(cat.shadow(sid)["first_state"]) + mask
    with guard(cat.path):
        hit = (
            cat.db()
            .execute(
                "SELECT first_state, states FROM shadows WHERE crossings = ? AND word = ? "
                'AND eps = ? AND "outer" = ?',
                [
                    rep.n,
                    word_bytes(rep.word),
                    eps_bytes(rep.eps),
                    -1 if rep.outer is None else rep.outer,
                ],
            )
            .fetchall()
        )
    if not hit:
        raise missing
    first, count = int(hit[0][0]), int(hit[0][1])
    if count == 1 << rep.n:
        return first + mask
    for i in range(first, first + count):
        if int(cat.state(i)["mask"]) == mask:
            return i
    raise missing


def _same_shadow(a: Diagram, b: Diagram) -> bool:
    return (a.word, a.eps, a.outer) == (b.word, b.eps, b.outer)


def _tree_shadow(cat: Catalogue, d: Diagram) -> int | None:
    """Shadow id of ``d`` in a kernel catalogue by the construction tree: retract ``I`` down to
    the straight string, then at each level step to the child of the stored ``first_child``
    plus the rank of the child among its parent's ``C_I+`` children (model order)."""
    orig, chain = d, []
    while d.n:
        parent = apply_move(d, Move("C_I-")).state
        chain.append((d, parent))
        d = parent
    sid = 0
    for child, parent in reversed(chain):
        kids = [
            apply_move(parent, m).state for m in candidate_moves(parent, ("C_I+",)) if m.mark == "U"
        ]
        rank = next((i for i, k in enumerate(kids) if _same_shadow(k, child)), None)
        if rank is None:  # pragma: no cover - every plane shadow is its parent's child
            return None
        sid = int(cat.tree(sid)["first_child"]) + rank
    row = cat.shadow(sid)
    stored = (bytes(row["word"]), bytes(row["eps"]), int(row["outer"]))
    outer = -1 if orig.outer is None else orig.outer
    if stored != (word_bytes(orig.word), eps_bytes(orig.eps), outer):
        raise CatalogueError(f"catalogue {cat.path} is damaged (its construction tree is wrong)")
    return sid


def get_state(cat: Catalogue, code: str) -> dict:
    """One state's record; :class:`CatalogueError` if the catalogue does not hold it."""
    return state_record(cat, find_state(cat, code))


def plan_from_straight(cat: Catalogue, code: str) -> list[tuple[str, str, float, str]]:
    """Cheapest plan from straight to ``code``: (move, class, cost, resulting code) per step."""
    return plan_to(cat, find_state(cat, code))


def plan_to(cat: Catalogue, sid: int) -> list[tuple[str, str, float, str]]:
    """Cheapest plan from straight to state ``sid`` along the stored predecessors."""
    chain, seen = [], set()
    while True:
        if sid in seen or len(seen) > cat.total:
            raise CatalogueError(f"catalogue {cat.path} is damaged (a predecessor chain loops)")
        seen.add(sid)
        d, st = state_diagram(cat, sid)
        chain.append((d, int(st["move"])))
        if int(st["pred"]) < 0:
            break
        sid = int(st["pred"])
    if d.n and len(chain) == 1:
        raise CatalogueError(
            f"state {state_code(cat, sid)} is not reachable from straight with these moves"
        )
    plan = []
    for (d, index), (pred, _i) in zip(chain, chain[1:], strict=False):
        move, cls = _pred_move(cat, index, pred)
        if move is None:
            raise CatalogueError(f"catalogue {cat.path} is damaged (a link without its move)")
        plan.append((move, cls, cat.settings.costs(cls), format_code(d, cat.settings.ends)))
    return plan[::-1]


def stats(cat: Catalogue) -> dict:
    """Counts by crossings, knot type and endpoint faces, plus the build settings (from the
    manifest, so it costs nothing on a big catalogue)."""
    m = cat.manifest
    st = m["stats"]
    try:
        by_n = {str(k): int(v) for k, v in st["by_crossings"].items()}
        rec = {
            "by_crossings": by_n,
            "total": sum(by_n.values()),
            "by_knot": {str(k): int(v) for k, v in st["by_knot"].items()},
            "by_endpoints": {str(k): int(v) for k, v in st["by_endpoints"].items()},
            "shadows_by_crossings": {str(k): int(v) for k, v in st["shadows_by_crossings"].items()},
            "edges": sum(cat.files[n][0] for n in _edge_files(cat)),
        }
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CatalogueError(f"catalogue {cat.path} is damaged (stats: {exc!r})") from None
    if rec["total"] != cat.total:
        raise CatalogueError(f"catalogue {cat.path} is damaged (counts disagree with its files)")
    return {
        **rec,
        "settings": m["settings"],
        "builder": m.get("builder"),
        "built_at": m.get("built_at"),
        "build_seconds": m.get("build_seconds"),
        "summary": m["summary"],
    }


def query(
    cat: Catalogue,
    crossings: int | None = None,
    knot: str | None = None,
    i_face: str | None = None,
    t_face: str | None = None,
    limit: int | None = 20,
) -> list[dict]:
    """States matching every given filter (``i_face``/``t_face``: ``inner`` or ``outer``), in
    id order (by crossings, then shadow, then mask)."""
    return [state_record(cat, i) for i in query_ids(cat, crossings, knot, i_face, t_face, limit)]


def _shadow_filter(crossings, i_face, t_face) -> tuple[list[str], list]:
    where, args = [], []
    if crossings is not None:
        where.append("crossings = ?")
        args.append(crossings)
    for col, val in (("i_outer", i_face), ("t_outer", t_face)):
        if val is not None:
            if val not in ("inner", "outer"):
                raise CatalogueError(f"endpoint face must be inner or outer, got {val!r}")
            where.append(f"{col} = ?")
            args.append(val == "outer")
    return where, args


def query_ids(cat, crossings=None, knot=None, i_face=None, t_face=None, limit=20) -> list[int]:
    """Ids of the states matching the filters, in id order.

    Without a knot filter the matching shadows are read (a small table) and their consecutive
    state ids listed; with one, the states' knot column is scanned and joined to the shadows.
    """
    where, args = _shadow_filter(crossings, i_face, t_face)
    cond = (" WHERE " + " AND ".join(where)) if where else ""
    if knot is None:
        sql = f"SELECT first_state, states FROM shadows{cond} ORDER BY id"
        out: list[int] = []
        with guard(cat.path):
            cur = cat.db().execute(sql, args)
            while limit is None or len(out) < limit:
                batch = cur.fetchmany(4096)
                if not batch:
                    break
                for first, count in batch:
                    out.extend(range(int(first), int(first) + int(count)))
        return out if limit is None else out[:limit]
    if knot not in cat.knots:
        return []
    sql = "SELECT id FROM states WHERE knot = ?"
    if where:
        sql += f" AND shadow IN (SELECT id FROM shadows{cond})"
    sql += " ORDER BY id" + (f" LIMIT {int(limit)}" if limit is not None else "")
    with guard(cat.path):
        return [int(r[0]) for r in cat.db().execute(sql, [cat.knots.index(knot), *args]).fetchall()]


def cheapest_with_knot(cat: Catalogue, knot: str, max_crossings: int) -> int | None:
    """Id of the cheapest kink-free state with at most ``max_crossings`` crossings whose closure
    is ``knot`` (ties: the smallest id), or None. The build records the cheapest per knot and
    level in the manifest, so this reads nothing else."""
    try:
        levels = cat.manifest["stats"].get("cheapest_kink_free", {}).get(knot, {})
        found = [(float(c), int(i)) for n, (c, i) in levels.items() if int(n) <= max_crossings]
    except (AttributeError, TypeError, ValueError) as exc:
        raise CatalogueError(f"catalogue {cat.path} is damaged (cheapest: {exc!r})") from None
    return min(found)[1] if found else None


def iter_states(cat: Catalogue) -> Iterator[dict]:
    """Every state record in id order."""
    for first, end, _name in cat.state_files:
        for i in range(first, end):
            yield state_record(cat, i)


def edges_of(cat: Catalogue, code: str) -> list[Edge]:
    """Outgoing edges of a state, generated on demand from the catalogue's settings."""
    from knotplan.catalogue.generic import steps_within
    from knotplan.core.canonical import canonical_code

    s = cat.settings
    src = state_code(cat, find_state(cat, code))
    d, _ = parse_code(src)
    out = []
    for st in steps_within(d, s.moves, s.max_crossings):
        dst = canonical_code(st.state, s.surface, s.ends)
        out.append(Edge(src, dst, str(st.move), st.cost_class, s.costs(st.cost_class)))
    return out


def _edge_files(cat: Catalogue) -> list[str]:
    return sorted(n for n in cat.files if n.startswith("edges-"))


def stored_edges(cat: Catalogue, code: str | None = None) -> list[Edge]:
    """Edges stored by ``build --edges`` (all, or those leaving ``code``)."""
    files = _edge_files(cat)
    if not files:
        return []
    where, args = "", []
    if code is not None:
        where, args = " WHERE src = ?", [find_state(cat, code)]
    names = ", ".join(f"'{cat.file(n).as_posix()}'" for n in files)
    sql = f"SELECT src, dst, move FROM read_parquet([{names}]){where} ORDER BY id"
    with guard(cat.path):
        rows = cat.db().execute(sql, args).fetchall()
    costs = cat.settings.costs
    out = []
    for src, dst, mv in rows:
        move, cls = _move(cat, int(mv))
        out.append(Edge(state_code(cat, src), state_code(cat, dst), move, cls, costs(cls)))
    return out


def has_stored_edges(cat: Catalogue) -> bool:
    return bool(_edge_files(cat))


def iter_edges(cat: Catalogue) -> Iterator[Edge]:
    """All edges: stored ones if the build kept them, else generated on demand (slow)."""
    if has_stored_edges(cat):
        yield from stored_edges(cat)
        return
    for rec in iter_states(cat):
        yield from edges_of(cat, rec["code"])


def _edge_json(e: Edge) -> str:
    return json.dumps(
        {
            "type": "edge",
            "src": e.src,
            "dst": e.dst,
            "move": e.move,
            "class": e.cost_class,
            "cost": e.cost,
        }
    )
