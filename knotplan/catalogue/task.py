"""One task of a kernel build: a run of a level's shadows, costed and written as part files.

A task depends only on files in ``PATH.partial/work/`` (the level's shadows, the previous
level's sorted keys and costs; in settled builds the settled costs; unoriented, the pairing of
states with their reversals), so the same tasks run in the building process
(:func:`local_runner`) or on a Dask cluster (:mod:`knotplan.catalogue.cluster`), and a task run
twice writes the same bytes. :mod:`knotplan.catalogue.build` makes the files and the tasks.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knotplan.catalogue import kernel as K
from knotplan.catalogue.tally import Tally
from knotplan.catalogue.writer import part_name, write_part
from knotplan.errors import CatalogueError

#: runner(tasks) -> results, in any order: how the tasks of one level are executed.
Runner = Callable[[list["LevelTask"]], Iterable[dict]]


@dataclass(frozen=True)
class LevelTask:
    """Shadows ``start:stop`` of level ``n``, to be costed and written into ``directory``."""

    directory: str
    n: int
    part: int
    start: int
    stop: int
    first_state: int  # id of the first state of shadow ``start``
    first_shadow: int  # id of shadow ``start``
    prev_base: int  # id of the previous level's first state
    cross: tuple[tuple[float, float], tuple[float, float]]
    kink: tuple[float, float]
    keep_cost: bool
    sphere: bool = False
    edges: bool = False  # also write every edge into the states of these shadows
    unoriented: bool = False  # keep one state of each reversal pair (knotplan.catalogue.reverse)
    out_state: int = -1  # id written for the first kept state (unoriented; else first_state)
    out_shadow: int = -1  # id written for the first shadow holding one (else first_shadow)
    mirror: int = 0  # added to a move id whose predecessor is stored reversed
    settled: bool = False  # costs come from knotplan.catalogue.settle, not computed
    moves: tuple[str, ...] = ()  # the build's move kinds (which inverse edges exist)
    down_first: int = 0  # id of the first inverse move in the manifest's moves
    bases: tuple[int, ...] = ()  # settled builds: oriented id of each level's first state
    row_first: tuple[int, ...] = ()  # settled builds: first move id of R_II+, R_II-, R_III


def work_dir(directory: str | Path) -> Path:
    """Where a build keeps the arrays its tasks read."""
    return Path(directory) / "work"


def load_work(directory: str, name: str, sl: slice | None = None) -> np.ndarray:
    """A work array (or a slice of it) read into memory."""
    a = np.load(work_dir(directory) / f"{name}.npy", mmap_mode="r")
    return np.ascontiguousarray(a[sl] if sl is not None else a)


def predecessor_index(directory: str, n: int, edges: dict) -> np.ndarray:
    """Index in level ``n - 1`` of each predecessor edge's shadow (0 where no edge)."""
    keys = load_work(directory, f"keys-{n - 1}")
    order = load_work(directory, f"order-{n - 1}")
    valid = np.arange(n + 2)[None, :] < edges["count"][:, None]
    pos = np.searchsorted(keys, edges["key"]).clip(0, len(keys) - 1)
    if not np.array_equal(keys[pos][valid], edges["key"][valid]):
        raise CatalogueError("kernel build failed: a predecessor shadow is missing")
    return np.where(valid, order[pos], 0)


def _binary(rows: np.ndarray):
    """A PyArrow binary array of the rows of a 2-d uint8 array (built from buffers, no loop)."""
    import pyarrow as pa

    count, width = rows.shape
    offsets = (np.arange(count + 1, dtype=np.int32) * width).tobytes()
    data = np.ascontiguousarray(rows).tobytes()
    return pa.Array.from_buffers(
        pa.binary(), count, [None, pa.py_buffer(offsets), pa.py_buffer(data)]
    )


def _shadow_columns(t: LevelTask, w, e, o, i_out, t_out, count) -> dict:
    held = count > 0
    first = t.out_state + np.concatenate(([0], np.cumsum(count)[:-1]))
    w, e = w[held], e[held]
    return {
        "id": t.out_shadow + np.arange(len(w)),
        "crossings": np.full(len(w), t.n, np.int8),
        "word": _binary(w.astype(np.uint8)),
        "eps": _binary((e > 0).astype(np.uint8)),
        "outer": o[held],
        "i_outer": i_out[held],
        "t_outer": t_out[held],
        "kinks": (w[:, 1:] == w[:, :-1]).sum(axis=1).astype(np.int8),
        "first_state": first[held],
        "states": count[held].astype(np.int32),
    }


def _knots(w, e, closable, tally: Tally) -> np.ndarray:
    """Knot id per state (-1 where the shadow is not closable), flat in (shadow, mask) order."""
    from knotplan.knots.fastknot import KnotNamer

    out = np.full((len(w), 1 << e.shape[1]), -1, np.int16)
    rows = np.nonzero(closable)[0]
    if rows.size:
        namer = KnotNamer()
        ids = namer.shadows(w[rows], e[rows])
        remap = np.array([tally.knot_index(x) for x in namer.names], np.int16)
        out[rows] = remap[ids]
    return out.ravel()


@dataclass(frozen=True)
class _Kept:
    """Which of a task's oriented states it writes: all of them, or (unoriented) one of each
    reversal pair, with predecessors as written ids and mirrored moves offset."""

    keep: np.ndarray  # flat (shadow, mask) bools
    count: np.ndarray  # kept states per shadow
    pred: np.ndarray
    move: np.ndarray


def _pairs_of(t: LevelTask, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Written id of each (oriented, valid) predecessor's pair, and whether the predecessor is
    stored reversed. Predecessors are one level down, or (settled builds, ``t.bases``) on any
    level."""
    work = work_dir(t.directory)
    if t.bases:
        bases = np.array(t.bases)
        level = np.searchsorted(bases, pred, side="right") - 1
    else:  # a layered build: every predecessor is on level n - 1
        bases = {t.n - 1: t.prev_base}
        level = np.full(len(pred), t.n - 1)
    cid, mirrored = np.empty(len(pred), np.int64), np.empty(len(pred), np.bool_)
    for m in np.unique(level).tolist():
        sel = level == m
        local = pred[sel] - bases[m]
        cid[sel] = np.load(work / f"cid-{m}.npy", mmap_mode="r")[local]
        mirrored[sel] = ~np.load(work / f"keep-{m}.npy", mmap_mode="r")[local]
    return cid, mirrored


def _kept(t: LevelTask, size: int, pred: np.ndarray, move: np.ndarray) -> _Kept:
    shadows = t.stop - t.start
    if not t.unoriented:
        return _Kept(np.ones(len(pred), np.bool_), np.full(shadows, size), pred, move)
    keep = load_work(t.directory, f"keep-{t.n}", slice(t.start * size, t.stop * size))
    pred, move = pred[keep], move[keep]
    has = pred >= 0
    cid, mirrored = _pairs_of(t, pred[has])
    out_pred, out_move = np.full(len(pred), -1, np.int64), move.astype(np.int32)
    out_pred[has] = cid
    out_move[has] = np.where(mirrored, move[has] + t.mirror, move[has])
    return _Kept(keep, keep.reshape(shadows, size).sum(axis=1), out_pred, out_move)


def _down_moves(move: np.ndarray, settings_moves: tuple[str, ...], first: int):
    """Inverse move id of each forward packed move id, and whether its kind is allowed."""
    from knotplan.catalogue.settle import INVERSE

    kind, rest = move % 3, move // 3
    mk, rest = (rest // 2) % 2, rest // 4
    io, k = (rest // 3) % 2, rest // 6
    allowed = np.isin(kind, [c for c, name in INVERSE.items() if name in settings_moves])
    return first + kind + 3 * (mk + 2 * (io + 2 * k)), allowed


def _kept_edges(t: LevelTask, e, edges, pred_index, moves: tuple[str, ...]) -> dict:
    """The edge columns of this task's states: every forward edge into them and (inverse
    moves) every inverse edge out of them; unoriented, only those leaving a kept state, between
    pairs."""
    ed = K.all_edges(e, edges, pred_index, t.prev_base, t.first_state)
    fwd = {"id": ed["dst"] * 16 + ed["rank"], "src": ed["src"], "dst": ed["dst"],
           "move": ed["move"]}  # fmt: skip
    parts = [fwd]
    if t.settled:
        down, ok = _down_moves(ed["move"], moves, t.down_first)
        fwd["id"] = fwd["id"] * 2
        parts.append({"id": fwd["id"][ok] + 1, "src": ed["dst"][ok], "dst": ed["src"][ok],
                      "move": down[ok].astype(np.int32)})  # fmt: skip
    parts += _row_edge_parts(t, e)
    columns = {c: np.concatenate([part[c] for part in parts]) for c in fwd}
    return _pair_edges(t, columns) if t.unoriented else columns


def _row_edge_parts(t: LevelTask, e) -> list[dict]:
    """The Reidemeister edges leaving this task's states (settled builds)."""
    from knotplan.catalogue import reidemeister as R

    sl, work, out = slice(t.start, t.stop), work_dir(t.directory), []
    w, o = load_work(t.directory, f"word-{t.n}", sl), load_work(t.directory, f"outer-{t.n}", sl)
    for kind, delta in ((R.R2_ADD, 2), (R.R2_REMOVE, -2), (R.R3, 0)):
        m = t.n + delta
        if not t.row_first or t.row_first[kind] < 0 or not 0 <= m < len(t.bases) - 1:
            continue
        rows = R.shadow_rows(w, e, o, kind)
        R.rows_targets(rows, np.load(work / f"keys-{m}.npy"), np.load(work / f"order-{m}.npy"))
        R.move_ids(kind, rows, np.load(work / f"rmoves-{kind}.npy"), t.row_first[kind])
        marks = 2 if kind == R.R2_ADD else 1
        out.append(R.row_edges(rows, t.n, marks, t.first_state, t.bases[m], 1 << 50))
    return out


def _pair_edges(t: LevelTask, part: dict) -> dict:
    """Oriented edges as edges between pairs, kept where they leave a kept state."""
    size = 1 << t.n
    flat = slice(t.start * size, t.stop * size)
    here = {"cid": load_work(t.directory, f"cid-{t.n}", flat),
            "keep": load_work(t.directory, f"keep-{t.n}", flat)}  # fmt: skip
    cols = {}
    for end in ("src", "dst"):
        ids = part[end]
        mine = (ids >= t.first_state) & (ids < t.first_state + ((t.stop - t.start) << t.n))
        cid = np.empty(len(ids), np.int64)
        keep = np.empty(len(ids), np.bool_)
        cid[mine] = here["cid"][ids[mine] - t.first_state]
        keep[mine] = here["keep"][ids[mine] - t.first_state]
        prev_cid, mirrored = _pairs_of(t, ids[~mine])
        cid[~mine], keep[~mine] = prev_cid, ~mirrored
        cols[end] = (cid, keep)
    sel = cols["src"][1]
    return {"id": part["id"][sel], "src": cols["src"][0][sel], "dst": cols["dst"][0][sel],
            "move": part["move"][sel]}  # fmt: skip


def _count(tally: Tally, t: LevelTask, w, i_out, t_out, kept: _Kept, knots, cost, ids) -> None:
    """Add the task's written states to ``tally`` (whose knot ids ``knots`` are)."""
    tally.shadow(t.n, int(np.count_nonzero(kept.count)))
    for a, b in ((False, False), (False, True), (True, False), (True, True)):
        hits = int(kept.count[(i_out == a) & (t_out == b)].sum())
        if hits:
            tally.states(t.n, hits, a, b)
    tally.knots_seen(knots.astype(np.int64))
    kink_free = np.repeat((w[:, 1:] != w[:, :-1]).all(axis=1), kept.count)
    tally.cheapest_seen(t.n, np.where(kink_free, knots, -1), cost, ids)


def run_task(t: LevelTask) -> dict:
    """Do one task (see the module docstring); its part files' entries and its counts."""
    sl = slice(t.start, t.stop)
    w, e = load_work(t.directory, f"word-{t.n}", sl), load_work(t.directory, f"eps-{t.n}", sl)
    o = load_work(t.directory, f"outer-{t.n}", sl)
    size = 1 << t.n
    edges = K.pred_edges(w, e, o)
    cross, kink = np.array(t.cross), np.array(t.kink)
    pred_index = predecessor_index(t.directory, t.n, edges)
    if t.settled:
        flat = slice(t.start * size, t.stop * size)
        names = ("cost", "pred", "move")
        best = {x: load_work(t.directory, f"final-{x}-{t.n}", flat) for x in names}
        best["pred"] = best["pred"].astype(np.int64)
    else:
        prev_cost = np.load(work_dir(t.directory) / f"cost-{t.n - 1}.npy", mmap_mode="r")
        best = K.cheapest(e, edges, pred_index, cross, kink, np.asarray(prev_cost), t.prev_base)
        best["move"] = K.move_ids(edges, best, t.n)
    if t.keep_cost:
        cost = np.load(work_dir(t.directory) / f"cost-{t.n}.npy", mmap_mode="r+")
        cost[t.start * size : t.stop * size] = best["cost"]
        cost.flush()
    kept = _kept(t, size, best["pred"], best["move"])
    i_out, t_out, same = K.endpoints(w, e, o)
    tally = Tally()
    knots = _knots(w, e, same if t.sphere else i_out & t_out, tally)[kept.keep]
    ids = t.out_state + np.arange(int(kept.count.sum()), dtype=np.int64)
    states = {
        "id": ids,
        "shadow": t.out_shadow + np.repeat(np.arange(np.count_nonzero(kept.count)),
                                           kept.count[kept.count > 0]),
        "mask": np.tile(np.arange(size, dtype=np.int32), len(w))[kept.keep],
        "cost": best["cost"][kept.keep],
        "pred": kept.pred,
        "move": kept.move,
        "knot": knots,
    }  # fmt: skip
    _count(tally, t, w, i_out, t_out, kept, knots, states["cost"], ids)
    sh_name, st_name = part_name("shadows", t.n, t.part), part_name("states", t.n, t.part)
    files = {
        sh_name: write_part(
            t.directory, sh_name, "shadows", _shadow_columns(t, w, e, o, i_out, t_out, kept.count)
        ),
        st_name: write_part(t.directory, st_name, "states", states),
    }
    if t.edges:
        name = part_name("edges", t.n, t.part)
        columns = _kept_edges(t, e, edges, pred_index, t.moves)
        files[name] = write_part(t.directory, name, "edges", columns)
    return {"files": files, "tally": tally}


def local_runner(tasks: list[LevelTask]) -> Iterator[dict]:
    """Run the tasks in this process, two at a time on a machine with two or more CPUs (the
    kernels and the Parquet writer release the GIL)."""
    threads = min(2, os.cpu_count() or 1)
    if threads == 1 or len(tasks) == 1:
        yield from map(run_task, tasks)
        return
    with ThreadPoolExecutor(threads) as pool:
        yield from pool.map(run_task, tasks)
