"""Building a catalogue: the kernel builder and the entry point :func:`build_catalogue` that
picks a builder, holds the lock and commits atomically.

The kernel builder works a crossing level at a time. The client makes the level's shadows from
the previous level (:func:`knotplan.catalogue.kernel.children`) and saves both levels as
``.npy`` files in ``PATH.partial/work/`` (unoriented: with the pairing of each state and its
reversal, :mod:`knotplan.catalogue.reverse`); the level is then cut into :class:`LevelTask` s
of about ``chunk_states`` states each. A task (:func:`run_task`) computes its shadows'
predecessor edges, the cheapest costs of all ``2**n`` masks and the closure knot types,
writes one shadows and one states part file, and its costs into the level's shared cost array.
With moves beyond the paper's, the client makes every level first and settles the costs over
all of them (:mod:`knotplan.catalogue.settle`); the tasks then read those costs. A task depends
only on files, so the same tasks run in this process or on a Dask cluster
(:mod:`knotplan.catalogue.cluster`); a task run twice writes the same bytes.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knotplan.catalogue import kernel as K
from knotplan.catalogue.store import BuildSettings, default_catalogue_path, remove_path
from knotplan.catalogue.tally import Progress, Tally
from knotplan.catalogue.writer import CatalogueWriter, part_name, write_part
from knotplan.errors import CatalogueError

CHUNK_STATES = 1 << 22  # states per task (bounds the memory of one task)
KINDS = ("C_I+", "C_T+", "R_I+")
SIDES = ("l", "r")
TS = (None, "cw", "ccw")
IOS = ("in", "out")

#: runner(tasks) -> results, in any order: how the tasks of one level are executed.
Runner = Callable[[list["LevelTask"]], Iterable[dict]]


def kernel_moves(max_crossings: int) -> list[tuple[str, str]]:
    """(text, class) for every packed move id up to ``max_crossings`` (unused ids included)."""
    out = []
    for code in range(K.move_code(0, 0, 0, 0, 0, 2 * max_crossings + 2)):
        rest, kind = divmod(code, 3)
        rest, side = divmod(rest, 2)
        rest, mark = divmod(rest, 2)
        rest, t = divmod(rest, 3)
        k, io = divmod(rest, 2)
        sym = ("+", "-")[mark] if kind == K.R_I else ("U", "L")[mark]
        args = [str(k), SIDES[side], sym] + ([TS[t]] if TS[t] else [])
        cls = f"RM_I+({IOS[io]})" if kind == K.R_I else f"CR+({sym},{IOS[io]})"
        out.append((f"{KINDS[kind]}({','.join(args)})", cls))
    return out


def cost_tables(settings: BuildSettings) -> tuple[np.ndarray, np.ndarray]:
    """``cross[mark, io]`` for ``CR+(U|L, in|out)`` and ``kink[io]`` for ``RM_I+(in|out)``."""
    c = settings.costs
    cross = np.array([[c(f"CR+({v},{io})") for io in IOS] for v in "UL"], np.float64)
    kink = np.array([c(f"RM_I+({io})") for io in IOS], np.float64)
    return cross, kink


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


def _work(directory: str | Path) -> Path:
    return Path(directory) / "work"


def _load(directory: str, name: str, sl: slice | None = None) -> np.ndarray:
    a = np.load(_work(directory) / f"{name}.npy", mmap_mode="r")
    return np.ascontiguousarray(a[sl] if sl is not None else a)


def _save_level(directory: Path, n: int, word, eps, outer, prev_keys_sorted, prev_order) -> None:
    work = _work(directory)
    work.mkdir(exist_ok=True)
    for name, arr in (
        (f"word-{n}", word),
        (f"eps-{n}", eps),
        (f"outer-{n}", outer),
        (f"keys-{n - 1}", prev_keys_sorted),
        (f"order-{n - 1}", prev_order),
    ):
        np.save(work / f"{name}.npy", arr)


def _pred_index(t: LevelTask, edges: dict) -> np.ndarray:
    keys, order = _load(t.directory, f"keys-{t.n - 1}"), _load(t.directory, f"order-{t.n - 1}")
    valid = np.arange(t.n + 2)[None, :] < edges["count"][:, None]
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
    work = _work(t.directory)
    bases = np.array(t.bases) if t.bases else np.array([t.prev_base, pred.max(initial=0) + 1])
    level = np.searchsorted(bases, pred, side="right") - 1
    cid, mirrored = np.empty(len(pred), np.int64), np.empty(len(pred), np.bool_)
    for m in np.unique(level).tolist():
        sel = level == m
        m_n = m if t.bases else t.n - 1
        local = pred[sel] - bases[m]
        cid[sel] = np.load(work / f"cid-{m_n}.npy", mmap_mode="r")[local]
        mirrored[sel] = ~np.load(work / f"keep-{m_n}.npy", mmap_mode="r")[local]
    return cid, mirrored


def _kept(t: LevelTask, size: int, pred: np.ndarray, move: np.ndarray) -> _Kept:
    shadows = t.stop - t.start
    if not t.unoriented:
        return _Kept(np.ones(len(pred), np.bool_), np.full(shadows, size), pred, move)
    keep = _load(t.directory, f"keep-{t.n}", slice(t.start * size, t.stop * size))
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
    if t.unoriented:
        parts = [_pair_edges(t, part) for part in parts]
    return {c: np.concatenate([part[c] for part in parts]) for c in fwd}


def _row_edge_parts(t: LevelTask, e) -> list[dict]:
    """The Reidemeister edges leaving this task's states (settled builds)."""
    from knotplan.catalogue import reidemeister as R

    sl, work, out = slice(t.start, t.stop), _work(t.directory), []
    w, o = _load(t.directory, f"word-{t.n}", sl), _load(t.directory, f"outer-{t.n}", sl)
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
    here = {"cid": _load(t.directory, f"cid-{t.n}", flat),
            "keep": _load(t.directory, f"keep-{t.n}", flat)}  # fmt: skip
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
    w, e = _load(t.directory, f"word-{t.n}", sl), _load(t.directory, f"eps-{t.n}", sl)
    o = _load(t.directory, f"outer-{t.n}", sl)
    size = 1 << t.n
    edges = K.pred_edges(w, e, o)
    cross, kink = np.array(t.cross), np.array(t.kink)
    pred_index = _pred_index(t, edges)
    if t.settled:
        flat = slice(t.start * size, t.stop * size)
        best = {x: _load(t.directory, f"final-{x}-{t.n}", flat) for x in ("cost", "pred", "move")}
        best["pred"] = best["pred"].astype(np.int64)
    else:
        prev_cost = np.load(_work(t.directory) / f"cost-{t.n - 1}.npy", mmap_mode="r")
        best = K.cheapest(e, edges, pred_index, cross, kink, np.asarray(prev_cost), t.prev_base)
        best["move"] = K.move_ids(edges, best, t.n)
    if t.keep_cost:
        cost = np.load(_work(t.directory) / f"cost-{t.n}.npy", mmap_mode="r+")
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


def _straight(writer: CatalogueWriter, tally: Tally, sphere: bool) -> None:
    """The straight string: state and shadow 0 (its own reversal)."""
    unknot = tally.knot_index("0_1")
    shadow = {"id": [0], "crossings": [0], "word": [b""], "eps": [b""],
              "outer": [-1 if sphere else 0], "i_outer": [not sphere], "t_outer": [not sphere],
              "kinks": [0], "first_state": [0], "states": [1]}  # fmt: skip
    writer.add(part_name("shadows", 0), "shadows", shadow)
    state = {"id": [0], "shadow": [0], "mask": [0], "cost": [0.0], "pred": [-1], "move": [-1],
             "knot": [unknot]}  # fmt: skip
    writer.add(part_name("states", 0), "states", state)
    tally.shadow(0)
    tally.states(0, 1, not sphere, not sphere)
    tally.knots_seen(np.array([unknot]))
    tally.cheapest_seen(0, np.array([unknot]), np.zeros(1), np.zeros(1, np.int64))


@dataclass
class _Level:
    """Where a level's ids start, oriented (the cost arrays' numbering) and written."""

    states: int = 1  # oriented id of the level's first state
    shadows: int = 1
    prev_base: int = 0  # oriented id of the previous level's first state
    out_states: int = 1  # written id of the level's first state
    out_shadows: int = 1


def _tasks(directory, n, s_count, at: _Level, count, settings, chunk, extra) -> list[LevelTask]:
    """The level's tasks; ``count`` is the number of written states per shadow; ``extra``
    holds the fields that depend on the whole build (mirror offset, bases, move ids)."""
    cross, kink = cost_tables(settings)
    step = max(1, chunk >> n)
    c = tuple(tuple(float(x) for x in row) for row in cross)
    k = tuple(float(x) for x in kink)
    states_before = np.concatenate(([0], np.cumsum(count)))
    shadows_before = np.concatenate(([0], np.cumsum(count > 0)))
    unoriented = settings.ends == "unoriented"
    return [
        LevelTask(
            str(directory), n, i, a, min(a + step, s_count), at.states + (a << n),
            at.shadows + a, at.prev_base, c, k, n < settings.max_crossings and not settings.settled,
            settings.surface == "sphere", settings.edges, unoriented,
            at.out_states + int(states_before[a]), at.out_shadows + int(shadows_before[a]),
            settled=settings.settled, moves=tuple(settings.moves),
            down_first=len(kernel_moves(settings.max_crossings)), **extra,
        )
        for i, a in enumerate(range(0, s_count, step))
    ]  # fmt: skip


def _pairs(work: Path, n: int, word, eps, outer, keys, base: int, ids: bool) -> np.ndarray:
    """Save ``keep-n`` and (if ``ids``: another level or the edges will look states of this
    one up) ``cid-n`` (see :mod:`knotplan.catalogue.reverse`) for an unoriented build; return
    the kept states per shadow."""
    from knotplan.catalogue.reverse import class_ids, reversed_shadows

    rw, re, ro, perm = reversed_shadows(word, eps, outer)
    order = np.argsort(keys, kind="stable")
    rkeys = K.shadow_keys(rw, re, ro)
    pos = np.searchsorted(keys[order], rkeys).clip(0, len(keys) - 1)
    if not np.array_equal(keys[order][pos], rkeys):
        raise CatalogueError("kernel build failed: a reversed shadow is missing")
    total = len(word) << n
    keep = np.lib.format.open_memmap(work / f"keep-{n}.npy", "w+", np.bool_, (total,))
    cid = None
    if ids:
        cid = np.lib.format.open_memmap(work / f"cid-{n}.npy", "w+", np.int64, (total,))
    count = class_ids(word, eps, outer, order[pos], perm, base, keep, cid)
    keep.flush()
    if cid is not None:
        cid.flush()
    return count


def _start(work: Path, writer: CatalogueWriter, tally: Tally, settings: BuildSettings):
    """Level 0 (the straight string) and the first level's inputs."""
    sphere = settings.surface == "sphere"
    _straight(writer, tally, sphere)
    work.mkdir(exist_ok=True)
    np.save(work / "cost-0.npy", np.zeros(1))
    np.save(work / "keep-0.npy", np.ones(1, np.bool_))
    np.save(work / "cid-0.npy", np.zeros(1, np.int64))
    word, eps = np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8)
    return word, eps, np.full(1, -1 if sphere else 0, np.int16)


def _drop(work: Path, n: int) -> None:
    for name in ("cost", "keys", "order", "word", "eps", "outer", "keep", "cid"):
        (work / f"{name}-{n}.npy").unlink(missing_ok=True)


@dataclass
class _Made:
    """A level as made by the client: its shadows and how many states each writes."""

    word: np.ndarray
    eps: np.ndarray
    outer: np.ndarray
    keys: np.ndarray
    count: np.ndarray
    at: _Level


def _make_level(writer: CatalogueWriter, n: int, prev: _Made, settings) -> _Made:
    """Level ``n``'s shadows from level ``n - 1``'s, saved for the tasks (with the pairing of
    reversed states when unoriented) and the construction tree's entries of level ``n - 1``."""
    work, at = _work(writer.tmp), prev.at
    order = np.argsort(prev.keys, kind="stable")
    word, eps, outer, parent = K.children(prev.word, prev.eps, prev.outer)
    _save_level(writer.tmp, n, word, eps, outer, prev.keys[order], order)
    keys = K.shadow_keys(word, eps, outer)
    parents, size = len(prev.word), 1 << n
    if settings.ends == "oriented":  # the tree numbers oriented shadows (find_state's fast path)
        first_child = at.shadows + np.searchsorted(parent, np.arange(parents))
        tree = {"id": at.shadows - parents + np.arange(parents), "first_child": first_child}
        writer.add(part_name("tree", n - 1), "tree", tree)
    count = np.full(len(word), size, np.int64)
    if settings.ends == "unoriented":
        ids = n < settings.max_crossings or settings.settled or settings.edges
        count = _pairs(work, n, word, eps, outer, keys, at.out_states, ids)
    if n < settings.max_crossings and not settings.settled:
        np.lib.format.open_memmap(work / f"cost-{n}.npy", "w+", np.float64, (len(word) * size,))
    return _Made(word, eps, outer, keys, count, at)


def _next_at(made: _Made, n: int) -> _Level:
    at = made.at
    return _Level(at.states + (len(made.word) << n), at.shadows + len(made.word), at.states,
                  at.out_states + int(made.count.sum()),
                  at.out_shadows + int(np.count_nonzero(made.count)))  # fmt: skip


def _run_level(writer, tally, n, made: _Made, settings, runner, progress, chunk, extra) -> dict:
    """Run level ``n``'s tasks, register their files, merge their counts."""
    t0 = time.perf_counter()
    tasks = _tasks(writer.tmp, n, len(made.word), made.at, made.count, settings, chunk, extra)
    for done, result in enumerate(runner(tasks), 1):
        for name, info in result["files"].items():
            writer.register(name, info)
        tally.merge(result["tally"])
        if progress:
            states = made.at.out_states + tally.by_crossings.get(n, 0)
            progress(f"{n} crossings", done, len(tasks), states)
    return {
        "shadows": int(np.count_nonzero(made.count)),
        "states": int(made.count.sum()),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def _settle(writer: CatalogueWriter, made: list[_Made], settings) -> dict:
    """Cheapest costs over all levels with every move of the build (see
    :mod:`knotplan.catalogue.settle`), saved for the tasks; the rounds taken, the Reidemeister
    moves' (text, class) list and the first id of each of their kinds."""
    from knotplan.catalogue import settle

    work = _work(writer.tmp)
    if _next_at(made[-1], settings.max_crossings).states >= 2**31:
        raise CatalogueError("a settled build holds state ids as int32: too many states")
    cross, kink = cost_tables(settings)
    levels = [{"cost": np.zeros(1), "pred": np.full(1, -1, np.int32),
               "move": np.full(1, -1, np.int32), "base": 0}]  # fmt: skip
    for n, m in enumerate(made[1:], 1):
        edges = K.pred_edges(m.word, m.eps, m.outer)
        t = LevelTask(str(writer.tmp), n, 0, 0, len(m.word), m.at.states, m.at.shadows,
                      m.at.prev_base, ((0, 0), (0, 0)), (0, 0), False)  # fmt: skip
        pred_index = _pred_index(t, edges)
        best = K.cheapest(m.eps, edges, pred_index, cross, kink, levels[-1]["cost"],
                          m.at.prev_base)  # fmt: skip
        move = K.move_ids(edges, best, n)
        # state ids stay below 2**31 up to MAX_LEVEL_ARRAY_BUILD_CROSSINGS: int32 halves them
        levels.append({"cost": best["cost"], "pred": best["pred"].astype(np.int32),
                       "move": move, "eps": m.eps, "edges": edges, "pred_index": pred_index,
                       "base": m.at.states})  # fmt: skip
        del best
    first = len(_base_moves(settings))
    tables, moves, row_first = _row_tables(work, made, settings, first)
    rounds = settle.settle(levels, settings, len(kernel_moves(settings.max_crossings)), cross,
                           kink, tables)  # fmt: skip
    for n, level in enumerate(levels[1:], 1):
        settle.save_level(work, n, level)
    return {"rounds": rounds, "moves": moves, "row_first": row_first}


def _row_tables(work: Path, made: list[_Made], settings, first: int):
    """The Reidemeister rows of every level (:mod:`knotplan.catalogue.reidemeister`) with
    their targets and move ids; the moves' (text, class) list and each kind's first id. Each
    kind's distinct moves are saved as ``rmoves-KIND`` for the tasks."""
    from knotplan.catalogue import reidemeister as R
    from knotplan.catalogue.settle import row_table

    top = settings.max_crossings
    tables, moves, row_first = [], [], [-1, -1, -1]
    kinds = ((R.R2_ADD, "R_II+", 2), (R.R2_REMOVE, "R_II-", -2), (R.R3, "R_III", 0))
    for kind, name, delta in kinds:
        if name not in settings.moves:
            continue
        found = []
        for n in range(len(made)):
            if 0 <= n + delta <= top and n >= {R.R2_ADD: 0, R.R2_REMOVE: 2, R.R3: 3}[kind]:
                rows = R.shadow_rows(made[n].word, made[n].eps, made[n].outer, kind)
                order = np.argsort(made[n + delta].keys, kind="stable")
                R.rows_targets(rows, made[n + delta].keys[order], order)
                found.append((n, rows))
        keys = np.unique(np.concatenate([R.move_keys(kind, r) for _n, r in found] or [[]]))
        keys = keys.astype(np.int64)
        np.save(work / f"rmoves-{kind}.npy", keys)
        row_first[kind] = first + len(moves)
        for n, rows in found:
            R.move_ids(kind, rows, keys, row_first[kind])
            tables.append(row_table(kind, rows, n, n + delta, settings))
        moves += R.move_list(kind, keys)
    return tables, moves, tuple(row_first)


def build_fast(
    settings: BuildSettings,
    writer: CatalogueWriter,
    progress: Progress | None = None,
    runner: Runner = local_runner,
    chunk_states: int = CHUNK_STATES,
) -> dict:
    """Build a catalogue over the paper's moves (and their inverses) with the kernel (see the
    module docstring); ``runner`` executes each level's tasks (here, or on Dask)."""
    if settings.max_crossings > K.KEY_MAX_CROSSINGS:
        raise CatalogueError(f"the kernel builder goes to {K.KEY_MAX_CROSSINGS} crossings")
    tally = Tally()
    work = _work(writer.tmp)
    word, eps, outer = _start(work, writer, tally, settings)
    made = [_Made(word, eps, outer, K.shadow_keys(word, eps, outer), np.ones(1, np.int64),
                  _Level(0, 0, 0, 0, 0))]  # fmt: skip
    levels = {0: {"shadows": 1, "states": 1, "seconds": 0.0}}
    run = (settings, runner, progress, chunk_states)
    for n in range(1, settings.max_crossings + 1):
        at = _next_at(made[-1], n - 1) if n > 1 else _Level()
        made.append(_make_level(writer, n, dataclasses.replace(made[-1], at=at), settings))
        if not settings.settled:  # levels one at a time: each needs only the previous costs
            extra = {"mirror": _move_table(settings).get("mirror_offset", 0)}
            levels[n] = _run_level(writer, tally, n, made[-1], *run, extra)
            _drop(work, n - 1)
    settled = {}
    if settings.settled:
        top_order = np.argsort(made[-1].keys, kind="stable")
        np.save(work / f"keys-{settings.max_crossings}.npy", made[-1].keys[top_order])
        np.save(work / f"order-{settings.max_crossings}.npy", top_order)
        settled = _settle(writer, made, settings)
        table = _move_table(settings, settled["moves"])
        bases = tuple(m.at.states for m in made[1:])
        extra = {"mirror": table.get("mirror_offset", 0), "bases": (0, *bases,
                 _next_at(made[-1], settings.max_crossings).states),
                 "row_first": settled["row_first"]}  # fmt: skip
        for n in range(1, settings.max_crossings + 1):
            levels[n] = _run_level(writer, tally, n, made[n], *run, extra)
    end = _next_at(made[-1], settings.max_crossings)
    remove_path(work)
    return {
        "states": end.out_states,
        "shadows": end.out_shadows,
        "levels": levels,
        **({"settle_rounds": settled["rounds"]} if settled else {}),
        **_move_table(settings, settled.get("moves", [])),
        **tally.as_json(),
    }


def _base_moves(settings: BuildSettings) -> list[tuple[str, str]]:
    """Forward kernel moves, then (builds with inverse moves) the inverse ones."""
    from knotplan.catalogue.settle import inverse_moves

    moves = kernel_moves(settings.max_crossings)
    return moves + inverse_moves(settings.max_crossings) if settings.inverse else moves


def _move_table(settings: BuildSettings, rows_moves=()) -> dict:
    """The manifest's moves: :func:`_base_moves`, the Reidemeister moves, and (unoriented) the
    whole list again for predecessors stored reversed."""
    moves = _base_moves(settings) + list(rows_moves)
    if settings.ends == "unoriented":
        return {"moves": moves + moves, "mirror_offset": len(moves)}
    return {"moves": moves}


def build_catalogue(
    settings: BuildSettings,
    path: str | Path | None = None,
    progress: Progress | None = None,
    builder: str = "auto",
    runner: Runner | None = None,
    chunk_states: int = CHUNK_STATES,
) -> dict:
    """Build a catalogue into ``path`` (default :func:`default_catalogue_path`); return a summary.

    ``builder`` is ``auto`` (the kernel where it applies), ``fast`` (the kernel) or ``generic``;
    ``runner`` runs the kernel's tasks elsewhere (:mod:`knotplan.catalogue.cluster`), each
    of about ``chunk_states`` states. The
    catalogue appears only when the build completes: until then it is ``PATH.partial`` and
    ``PATH`` is untouched.
    """
    settings.check()
    target = Path(path) if path is not None else default_catalogue_path()
    use_fast = settings.fast if builder == "auto" else builder == "fast"
    if use_fast and not settings.fast:
        raise CatalogueError(
            "the fast builder needs the paper's three moves, and with --ends unoriented C_I- "
            "and C_T- together or neither"
        )
    if runner is not None and not use_fast:
        raise CatalogueError("only the kernel builder runs on a cluster (see docs/catalogue.md)")
    writer = CatalogueWriter(target, settings)
    t0 = time.perf_counter()
    try:
        if use_fast:
            out = build_fast(settings, writer, progress, runner or local_runner, chunk_states)
        else:
            from knotplan.catalogue.generic import build_generic

            out = build_generic(settings, writer, progress)
        name = "fast" if use_fast else "generic"
        manifest_only = ("moves", "knots", "stats", "mirror_offset")
        summary = {k: v for k, v in out.items() if k not in manifest_only}
        summary["builder"] = name
        writer.commit(
            {
                "builder": name,
                "moves": out["moves"],
                **({"mirror_offset": out["mirror_offset"]} if "mirror_offset" in out else {}),
                "knots": out["knots"],
                "stats": out["stats"],
                "summary": summary,
            }
        )
    except BaseException:
        writer.abort()
        raise
    return {**summary, "path": str(target), "seconds": round(time.perf_counter() - t0, 3)}
