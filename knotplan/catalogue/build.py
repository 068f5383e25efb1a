"""Building a catalogue: the kernel builder and the entry point :func:`build_catalogue` that
picks a builder, holds the lock and commits atomically.

The kernel builder works a crossing level at a time. The client makes the level's shadows from
the previous level (:func:`knotplan.catalogue.kernel.children`) and saves both levels as
``.npy`` files in ``PATH.partial/work/`` (unoriented: with the pairing of each state and its
reversal, :mod:`knotplan.catalogue.reverse`); the level is then cut into tasks
(:mod:`knotplan.catalogue.task`) of about ``chunk_states`` states each. A task computes its
shadows' predecessor edges, the cheapest costs of all ``2**n`` masks and the closure knot
types, writes one shadows and one states part file, and its costs into the level's shared cost
array.
With moves beyond the paper's, the client makes every level first and settles the costs over
all of them (:mod:`knotplan.catalogue.settle`); the tasks then read those costs. A task depends
only on files, so the same tasks run in this process or on a Dask cluster
(:mod:`knotplan.catalogue.cluster`); a task run twice writes the same bytes.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knotplan.catalogue import kernel as K
from knotplan.catalogue.store import BuildSettings, default_catalogue_path, remove_path
from knotplan.catalogue.tally import Progress, Tally
from knotplan.catalogue.task import (
    LevelTask,
    Runner,
    local_runner,
    predecessor_index,
    work_dir,
)
from knotplan.catalogue.writer import CatalogueWriter, part_name
from knotplan.errors import CatalogueError

CHUNK_STATES = 1 << 22  # states per task (bounds the memory of one task)
KINDS = ("C_I+", "C_T+", "R_I+")
SIDES = ("l", "r")
TS = (None, "cw", "ccw")
IOS = ("in", "out")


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


def _save_level(directory: Path, n: int, word, eps, outer, prev_keys_sorted, prev_order) -> None:
    work = work_dir(directory)
    work.mkdir(exist_ok=True)
    for name, arr in (
        (f"word-{n}", word),
        (f"eps-{n}", eps),
        (f"outer-{n}", outer),
        (f"keys-{n - 1}", prev_keys_sorted),
        (f"order-{n - 1}", prev_order),
    ):
        np.save(work / f"{name}.npy", arr)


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
    work, at = work_dir(writer.tmp), prev.at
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

    work = work_dir(writer.tmp)
    if _next_at(made[-1], settings.max_crossings).states >= 2**31:
        raise CatalogueError("a settled build holds state ids as int32: too many states")
    cross, kink = cost_tables(settings)
    levels = [{"cost": np.zeros(1), "pred": np.full(1, -1, np.int32),
               "move": np.full(1, -1, np.int32), "base": 0}]  # fmt: skip
    for n, m in enumerate(made[1:], 1):
        edges = K.pred_edges(m.word, m.eps, m.outer)
        pred_index = predecessor_index(str(writer.tmp), n, edges)
        # state ids stay below 2**31 up to MAX_LEVEL_ARRAY_BUILD_CROSSINGS: int32 halves them
        best = K.cheapest(m.eps, edges, pred_index, cross, kink, levels[-1]["cost"],
                          m.at.prev_base, np.int32)  # fmt: skip
        move = K.move_ids(edges, best, n)
        levels.append({"cost": best["cost"], "pred": best["pred"], "move": move, "eps": m.eps,
                       "edges": edges, "pred_index": pred_index, "base": m.at.states})  # fmt: skip
        del best  # its rank and mark arrays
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
    work = work_dir(writer.tmp)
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
