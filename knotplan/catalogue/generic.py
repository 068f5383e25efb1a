"""The generic catalogue builder: breadth-first search from straight over any move set, then
Dijkstra. Slow (every state is a Python :class:`~knotplan.core.diagram.Diagram`), but it is the
reference the kernel builder is checked against, and it serves the settings the kernel does
not: move sets without all of the paper's moves, and unoriented ends with ``C_I-`` but not
``C_T-`` (or the reverse). Its unoriented graph applies the moves to the stored tracing."""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterable, Iterator

import numpy as np

from knotplan.catalogue.store import BuildSettings, eps_bytes, word_bytes
from knotplan.catalogue.tally import Progress, Tally
from knotplan.catalogue.writer import CatalogueWriter, part_name
from knotplan.core.canonical import canonical
from knotplan.core.diagram import Diagram, mask_of
from knotplan.core.moves import Step, apply_move, candidate_moves
from knotplan.core.notation import format_code
from knotplan.errors import MoveError
from knotplan.knots.closure import closable, knot_name
from knotplan.planning.costs import CostModel
from knotplan.planning.search import kinks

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


def steps_within(d: Diagram, kinds: Iterable[str], max_crossings: int) -> Iterator[Step]:
    """Legal steps of the given kinds whose result has at most ``max_crossings`` crossings."""
    room = [k for k in kinds if d.n + DELTA[k] <= max_crossings]
    for m in candidate_moves(d, room):
        try:
            yield apply_move(d, m)
        except MoveError:  # pragma: no cover - candidate_moves only yields legal moves
            continue


def explore(settings: BuildSettings, progress: Progress | None):
    """Breadth-first search from straight: (reps, codes, edges as (src, dst, move, class))."""
    start = canonical(Diagram.straight(settings.surface), settings.surface, settings.ends)
    reps = [start]
    index = {format_code(start, settings.ends): 0}
    edges: list[tuple[int, int, str, str]] = []
    queue = deque([0])
    done = 0
    while queue:
        i = queue.popleft()
        for st in steps_within(reps[i], settings.moves, settings.max_crossings):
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
    return reps, edges


def dijkstra(n: int, edges: list[tuple[int, int, str, str]], cost: CostModel):
    """Minimum cost from state 0 and the edge index reaching each state on a cheapest path."""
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


def _shadow_key(d: Diagram) -> tuple:
    return (d.n, d.word, d.eps, -1 if d.outer is None else d.outer)


def _shadow_row(sid: int, d: Diagram, first_state: int) -> dict:
    return {
        "id": sid,
        "crossings": d.n,
        "word": word_bytes(d.word),
        "eps": eps_bytes(d.eps),
        "outer": -1 if d.outer is None else d.outer,
        "i_outer": d.endpoint_in_outer("I"),
        "t_outer": d.endpoint_in_outer("T"),
        "kinks": kinks(d),
        "first_state": first_state,
        "states": 0,
    }


def _columns(rows: list[dict]) -> dict[str, list]:
    return {k: [r[k] for r in rows] for k in rows[0]} if rows else {}


def _tables(reps, order, dist, pred, edges, move_id, tally: Tally):
    """Shadow rows and per-crossing state rows, in id order."""
    new_id = {old: k for k, old in enumerate(order)}
    shadows: dict[tuple, dict] = {}
    states: dict[int, list[dict]] = {}
    for k, i in enumerate(order):
        d = reps[i]
        key = _shadow_key(d)
        if key not in shadows:
            shadows[key] = _shadow_row(len(shadows), d, k)
            tally.shadow(d.n)
        sh = shadows[key]
        sh["states"] += 1
        e = pred[i]
        knot = tally.knot_index(knot_name(d)) if closable(d) else -1
        states.setdefault(d.n, []).append(
            {
                "id": k,
                "shadow": sh["id"],
                "mask": mask_of(d.word, d.over),
                "cost": dist[i],
                "pred": new_id[edges[e][0]] if e >= 0 else -1,
                "move": move_id[edges[e][2], edges[e][3]] if e >= 0 else -1,
                "knot": knot,
            }
        )
        tally.states(d.n, 1, sh["i_outer"], sh["t_outer"])
        tally.knots_seen(np.array([knot]))
        if sh["kinks"] == 0:
            tally.cheapest_seen(d.n, np.array([knot]), np.array([dist[i]]), np.array([k]))
    return list(shadows.values()), states, new_id


def build_generic(
    settings: BuildSettings, writer: CatalogueWriter, progress: Progress | None = None
) -> dict:
    """Plain BFS + Dijkstra over any settings, stored in the common format (states ordered by
    crossings, shadow, mask)."""
    reps, edges = explore(settings, progress)
    dist, pred = dijkstra(len(reps), edges, settings.costs)
    order = sorted(
        range(len(reps)), key=lambda i: (_shadow_key(reps[i]), mask_of(reps[i].word, reps[i].over))
    )
    moves = sorted({(m, c) for _s, _d, m, c in edges})
    move_id = {m: i for i, m in enumerate(moves)}
    tally = Tally()
    shadows, states, new_id = _tables(reps, order, dist, pred, edges, move_id, tally)
    writer.add(part_name("shadows"), "shadows", _columns(shadows))
    for n, rows in sorted(states.items()):
        writer.add(part_name("states", n), "states", _columns(rows))
    if settings.edges:
        writer.add(
            part_name("edges"),
            "edges",
            {
                "id": list(range(len(edges))),
                "src": [new_id[s] for s, _t, _m, _c in edges],
                "dst": [new_id[t] for _s, t, _m, _c in edges],
                "move": [move_id[m, c] for _s, _t, m, c in edges],
            },
        )
    return {
        "states": len(reps),
        "shadows": len(shadows),
        "edges": len(edges),
        "moves": [list(m) for m in moves],
        **tally.as_json(),
    }
