"""Cheapest costs over move sets beyond the paper's: inverse moves, Reidemeister II and III.

Every inverse move (``R_I-``, ``C_I-``, ``C_T-``) undoes one of the paper's moves, so those
edges are the levels' predecessor edges (:func:`knotplan.catalogue.kernel.pred_edges`) read
both ways: up with the forward move's class ``CR+(m, io)`` / ``RM_I+(io)``, down with the
inverse's ``CR-(m, io)`` / ``RM_I-(io)`` (same mark and in/out, as
:func:`knotplan.core.moves.preview` prices them). ``R_II+`` (two levels up), ``R_II-`` (two
down) and ``R_III`` (within a level) come as rows (:mod:`knotplan.catalogue.reidemeister`).

A cheapest path may then go up and come down, so the layered programme is not enough:
:func:`settle` starts from it and relaxes every edge, down the levels and up, until nothing
changes (Bellman-Ford ordered by level; it ends because all costs are positive). A state's
predecessor is where its cheapest last move starts, on any level.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import njit

from knotplan.catalogue.kernel import C_I, C_T, R_I, edge_mask
from knotplan.catalogue.reidemeister import R2_ADD, R2_REMOVE, relax_rows

#: Flags of a shadow: its up, down and Reidemeister-row edges need relaxing.
UP, DOWN, ROWS = 1, 2, 4
ALL = UP | DOWN | ROWS

#: The inverse kinds, by the kernel's edge kind of the move they undo.
INVERSE = {C_I: "C_I-", C_T: "C_T-", R_I: "R_I-"}


@njit(cache=True, nogil=True)
def down_code(kind, mk, io, k, first):
    """Packed id of the inverse of a kernel edge (after the ``first`` forward ids)."""
    return first + kind + 3 * (mk + 2 * (io + 2 * k))


def inverse_moves(max_crossings: int) -> list[tuple[str, str]]:
    """(text, class) of every packed inverse move id (unused ids included), from id 0."""
    out = []
    for code in range(down_code(0, 0, 0, 2 * max_crossings + 2, 0)):
        rest, kind = divmod(code, 3)
        rest, mark = divmod(rest, 2)
        k, io = divmod(rest, 2)
        where = ("in", "out")[io]
        if kind == R_I:
            out.append((f"R_I-({k + 1})", f"RM_I-({where})"))
        else:
            out.append((INVERSE[kind], f"CR-({'UL'[mark]},{where})"))
    return out


@njit(cache=True, nogil=True)
def _step(kind, mk, io, cross, kink):
    return kink[io] if kind == R_I else cross[mk, io]


@njit(cache=True, nogil=True)
def _down(eps, e_pred, e_c, e_kind, e_io, e_k, e_count, allowed, cross, kink, first_move,
          cost_x, base_x, active, low_x, cost_p, pred_p, move_p, flags_p, high_p):  # fmt: skip
    """Relax the inverse edges from the ``active`` shadows of level ``n`` (``cost_x``) down to
    ``n - 1``, flagging the shadows whose costs change there. An edge is skipped whole when
    its source shadow's least cost (``low_x``) plus the cheaper of its two marks' costs
    cannot undercut the target shadow's greatest cost (``high_p``, an upper bound)."""
    s_count, n = eps.shape
    size = 1 << n
    half = size >> 1
    changed = 0
    for s in range(s_count):
        if not active[s]:
            continue
        for r in range(e_count[s]):
            kind = e_kind[s, r]
            if not allowed[kind]:
                continue
            io = e_io[s, r]
            least = min(_step(kind, 0, io, cross, kink), _step(kind, 1, io, cross, kink))
            if low_x[s] + least >= high_p[e_pred[s, r]]:
                continue
            c = e_c[s, r]
            for msk in range(size):
                pm, mk = edge_mask(kind, c, eps[s, c], msk)
                v = cost_x[s * size + msk] + _step(kind, mk, e_io[s, r], cross, kink)
                pi = e_pred[s, r] * half + pm
                if v < cost_p[pi]:
                    cost_p[pi] = v
                    pred_p[pi] = base_x + s * size + msk
                    move_p[pi] = down_code(kind, mk, e_io[s, r], e_k[s, r], first_move)
                    flags_p[e_pred[s, r]] = ALL
                    changed += 1
    return changed


@njit(cache=True, nogil=True)
def _up(eps, e_pred, e_c, e_kind, e_side, e_t, e_io, e_k, e_count, cross, kink, cost_p,
        base_p, active, cost_x, pred_x, move_x, flags_x):  # fmt: skip
    """Relax the forward edges from the ``active`` shadows of level ``n - 1`` (``cost_p``) up
    to ``n``, flagging the shadows whose costs change there."""
    s_count, n = eps.shape
    size = 1 << n
    half = size >> 1
    changed = 0
    for s in range(s_count):
        for r in range(e_count[s]):
            if not active[e_pred[s, r]]:
                continue
            kind, c = e_kind[s, r], e_c[s, r]
            for msk in range(size):
                pm, mk = edge_mask(kind, c, eps[s, c], msk)
                v = cost_p[e_pred[s, r] * half + pm] + _step(kind, mk, e_io[s, r], cross, kink)
                i = s * size + msk
                if v < cost_x[i]:
                    cost_x[i] = v
                    pred_x[i] = base_p + e_pred[s, r] * half + pm
                    rest = np.int64(e_t[s, r]) + 3 * (e_io[s, r] + 2 * np.int64(e_k[s, r]))
                    move_x[i] = kind + 3 * (e_side[s, r] + 2 * (mk + 2 * rest))
                    flags_x[s] = ALL
                    changed += 1
    return changed


def _take(level: dict, bit: int) -> np.ndarray:
    """The shadows flagged for ``bit`` (their edges of that kind need relaxing); unflag them."""
    active = (level["flags"] & bit) != 0
    level["flags"] &= ~np.uint8(bit)
    return active


def settle(levels: list[dict], settings, first_move: int, up_cross, up_kink, tables=()) -> int:
    """Relax until no cost changes; return the rounds taken.

    ``levels[n]`` (n >= 1) holds the level's ``eps``, ``edges`` (predecessor edges),
    ``pred_index`` and its ``cost``, ``pred`` and ``move`` arrays (flat, (shadow, mask) order;
    changed in place; level 0 is the straight string) and ``base``, its first state's id;
    ``up_cross``/``up_kink`` price the forward moves as in
    :func:`knotplan.catalogue.kernel.cheapest`; ``tables`` are Reidemeister rows
    (:func:`row_table`). Each shadow carries flags saying which kinds of its edges (up, down,
    rows) still need relaxing since its costs last changed, so later rounds touch only what
    changed; the costs given come from the layered programme, whose up edges are relaxed."""
    c = settings.costs
    down_cross = np.array([[c(f"CR-({v},{io})") for io in ("in", "out")] for v in "UL"])
    down_kink = np.array([c(f"RM_I-({io})") for io in ("in", "out")])
    allowed = np.array([INVERSE[k] in settings.moves for k in (C_I, C_T, R_I)])
    for n, level in enumerate(levels):
        count = len(level["eps"]) if n else 1
        level["flags"] = np.full(count, DOWN | ROWS, np.uint8)
    rounds = 0
    while True:
        rounds += 1
        changed = _relax_tables(tables, levels)
        for n in range(len(levels) - 1, 0, -1) if allowed.any() else ():
            x, p = levels[n], levels[n - 1]
            e = x["edges"]
            changed += _down(x["eps"], x["pred_index"], e["c"], e["kind"], e["io"], e["k"],
                             e["count"], allowed, down_cross, down_kink, first_move, x["cost"],
                             x["base"], _take(x, DOWN), _per_shadow(x, np.min), p["cost"],
                             p["pred"], p["move"], p["flags"],
                             _per_shadow(p, np.max))  # fmt: skip
        for n in range(1, len(levels)):
            x, p = levels[n], levels[n - 1]
            e = x["edges"]
            changed += _up(x["eps"], x["pred_index"], e["c"], e["kind"], e["side"], e["t"],
                           e["io"], e["k"], e["count"], up_cross, up_kink, p["cost"],
                           p["base"], _take(p, UP), x["cost"], x["pred"], x["move"],
                           x["flags"])  # fmt: skip
        if not changed:
            return rounds


def _per_shadow(level: dict, reduce) -> np.ndarray:
    """``reduce`` (min or max) of each shadow's state costs."""
    count = len(level["eps"]) if "eps" in level else 1
    return reduce(level["cost"].reshape(count, -1), axis=1)


def _relax_tables(tables, levels: list[dict]) -> int:
    """Relax every row table from the shadows flagged for rows at its source level."""
    active = {a: _take(levels[a], ROWS) for a in sorted({tab["a"] for tab in tables})}
    return sum(_relax_table(tab, levels, active[tab["a"]]) for tab in tables)


def row_table(kind: int, rows: dict, a: int, b: int, settings) -> dict:
    """Rows of one kind from level ``a`` to level ``b``, with their step costs."""
    c = settings.costs
    if kind == R2_ADD:
        step = np.array([[c(f"RM_II+({v},{io})") for io in ("in", "out")] for v in "UL"])
    else:
        one = c("RM_II-" if kind == R2_REMOVE else "RM_III")
        step = np.array([[one, one]])
    return {"kind": kind, "rows": rows, "a": a, "b": b, "step": step,
            "marks": 2 if kind == R2_ADD else 1}  # fmt: skip


def _relax_table(tab: dict, levels: list[dict], active: np.ndarray) -> int:
    r, x, y = tab["rows"], levels[tab["a"]], levels[tab["b"]]
    if not len(r["src"]):
        return 0
    return relax_rows(r["src"], r["dst"], r["io"], r["mid"], r["bc"], r["bf"], r["cond"],
                      r["ncond"], tab["a"], r["nb"], tab["marks"], tab["step"], x["cost"],
                      x["base"], active, _per_shadow(x, np.min), y["cost"], y["pred"],
                      y["move"], y["flags"], _per_shadow(y, np.max))  # fmt: skip


def save_level(work: Path, n: int, level: dict) -> None:
    """Write a settled level's ``cost``, ``pred`` and ``move`` for the tasks to read."""
    for name in ("cost", "pred", "move"):
        np.save(work / f"final-{name}-{n}.npy", level[name])
