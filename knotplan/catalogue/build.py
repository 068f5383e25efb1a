"""Building a catalogue: the kernel builder (plane, oriented, the paper's moves) and the entry
point :func:`build_catalogue` that picks a builder, holds the lock and commits atomically.

The kernel builder works a crossing level at a time. The client makes the level's shadows from
the previous level (:func:`knotplan.catalogue.kernel.children`) and saves both levels as
``.npy`` files in ``PATH.partial/work/``; the level is then cut into :class:`LevelTask` s of
about ``chunk_states`` states each. A task (:func:`run_task`) computes its shadows'
predecessor edges, the cheapest costs of all ``2**n`` masks and the closure knot types,
writes one shadows and one states part file, and its costs into the level's shared cost array.
A task depends only on files, so the same tasks run in this process or on a Dask cluster
(:mod:`knotplan.catalogue.cluster`); a task run twice writes the same bytes.
"""

from __future__ import annotations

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


def _shadow_columns(t: LevelTask, w, e, o, i_out, t_out) -> dict:
    s_count, size = len(w), 1 << t.n
    return {
        "id": t.first_shadow + np.arange(s_count),
        "crossings": np.full(s_count, t.n, np.int8),
        "word": _binary(w.astype(np.uint8)),
        "eps": _binary((e > 0).astype(np.uint8)),
        "outer": o,
        "i_outer": i_out,
        "t_outer": t_out,
        "kinks": (w[:, 1:] == w[:, :-1]).sum(axis=1).astype(np.int8),
        "first_state": t.first_state + np.arange(s_count, dtype=np.int64) * size,
        "states": np.full(s_count, size, np.int32),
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


def run_task(t: LevelTask) -> dict:
    """Do one task (see the module docstring); its part files' entries and its counts."""
    sl = slice(t.start, t.stop)
    w, e = _load(t.directory, f"word-{t.n}", sl), _load(t.directory, f"eps-{t.n}", sl)
    o = _load(t.directory, f"outer-{t.n}", sl)
    size = 1 << t.n
    edges = K.pred_edges(w, e, o)
    prev_cost = np.load(_work(t.directory) / f"cost-{t.n - 1}.npy", mmap_mode="r")
    cross, kink = np.array(t.cross), np.array(t.kink)
    pred_index = _pred_index(t, edges)
    best = K.cheapest(e, edges, pred_index, cross, kink, np.asarray(prev_cost), t.prev_base)
    i_out, t_out, same = K.endpoints(w, e, o)
    tally = Tally()
    knots = _knots(w, e, same if t.sphere else i_out & t_out, tally)
    states = {
        "id": t.first_state + np.arange(len(w) * size, dtype=np.int64),
        "shadow": t.first_shadow + np.repeat(np.arange(len(w)), size),
        "mask": np.tile(np.arange(size, dtype=np.int32), len(w)),
        "cost": best["cost"],
        "pred": best["pred"],
        "move": K.move_ids(edges, best, t.n),
        "knot": knots,
    }
    if t.keep_cost:
        cost = np.load(_work(t.directory) / f"cost-{t.n}.npy", mmap_mode="r+")
        cost[t.start * size : t.stop * size] = best["cost"]
        cost.flush()
    tally.shadow(t.n, len(w))
    for a, b in ((False, False), (False, True), (True, False), (True, True)):
        hits = int(np.count_nonzero((i_out == a) & (t_out == b)))
        if hits:
            tally.states(t.n, hits * size, a, b)
    tally.knots_seen(knots.astype(np.int64))
    kink_free = np.repeat((w[:, 1:] != w[:, :-1]).all(axis=1), size)
    tally.cheapest_seen(t.n, np.where(kink_free, knots, -1), best["cost"], states["id"])
    sh_name, st_name = part_name("shadows", t.n, t.part), part_name("states", t.n, t.part)
    files = {
        sh_name: write_part(
            t.directory, sh_name, "shadows", _shadow_columns(t, w, e, o, i_out, t_out)
        ),
        st_name: write_part(t.directory, st_name, "states", states),
    }
    if t.edges:
        ed = K.all_edges(e, edges, pred_index, t.prev_base, t.first_state)
        columns = {"id": ed["dst"] * 16 + ed["rank"], "src": ed["src"], "dst": ed["dst"],
                   "move": ed["move"]}  # fmt: skip
        name = part_name("edges", t.n, t.part)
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


def _tasks(directory, n, s_count, states, shadows, prev_base, settings, chunk) -> list[LevelTask]:
    cross, kink = cost_tables(settings)
    step = max(1, chunk >> n)
    keep = n < settings.max_crossings
    c = tuple(tuple(float(x) for x in row) for row in cross)
    k = tuple(float(x) for x in kink)
    return [
        LevelTask(
            str(directory),
            n,
            i,
            a,
            min(a + step, s_count),
            states + (a << n),
            shadows + a,
            prev_base,
            c,
            k,
            keep,
            settings.surface == "sphere",
            settings.edges,
        )
        for i, a in enumerate(range(0, s_count, step))
    ]


def build_fast(
    settings: BuildSettings,
    writer: CatalogueWriter,
    progress: Progress | None = None,
    runner: Runner = local_runner,
    chunk_states: int = CHUNK_STATES,
) -> dict:
    """Build an oriented catalogue (plane or sphere) over the paper's moves with the kernel
    (see the module docstring); ``runner`` executes each level's tasks (here, or on Dask)."""
    if settings.max_crossings > K.KEY_MAX_CROSSINGS:
        raise CatalogueError(f"the kernel builder goes to {K.KEY_MAX_CROSSINGS} crossings")
    tally = Tally()
    sphere = settings.surface == "sphere"
    _straight(writer, tally, sphere)
    word, eps = np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8)
    outer = np.full(1, -1 if sphere else 0, np.int16)
    work = _work(writer.tmp)
    work.mkdir(exist_ok=True)
    np.save(work / "cost-0.npy", np.zeros(1))
    states, shadows, prev_base = 1, 1, 0
    levels = {0: {"shadows": 1, "states": 1, "seconds": 0.0}}
    for n in range(1, settings.max_crossings + 1):
        t0 = time.perf_counter()
        keys = K.shadow_keys(word, eps, outer)
        order = np.argsort(keys, kind="stable")
        parents = len(word)
        word, eps, outer, parent = K.children(word, eps, outer)
        _save_level(writer.tmp, n, word, eps, outer, keys[order], order)
        first_child = shadows + np.searchsorted(parent, np.arange(parents))
        tree = {"id": shadows - parents + np.arange(parents), "first_child": first_child}
        writer.add(part_name("tree", n - 1), "tree", tree)
        s_count, size = len(word), 1 << n
        if n < settings.max_crossings:
            np.lib.format.open_memmap(work / f"cost-{n}.npy", "w+", np.float64, (s_count * size,))
        tasks = _tasks(writer.tmp, n, s_count, states, shadows, prev_base, settings, chunk_states)
        done = 0
        for result in runner(tasks):
            for name, info in result["files"].items():
                writer.register(name, info)
            tally.merge(result["tally"])
            done += 1
            if progress:
                progress(f"{n} crossings", done, len(tasks), states + tally.by_crossings.get(n, 0))
        for old in (
            f"cost-{n - 1}",
            f"keys-{n - 1}",
            f"order-{n - 1}",
            f"word-{n - 1}",
            f"eps-{n - 1}",
            f"outer-{n - 1}",
        ):
            (work / f"{old}.npy").unlink(missing_ok=True)
        prev_base = states
        states += s_count * size
        shadows += s_count
        levels[n] = {
            "shadows": s_count,
            "states": s_count * size,
            "seconds": round(time.perf_counter() - t0, 3),
        }
    remove_path(work)
    return {
        "states": states,
        "shadows": shadows,
        "levels": levels,
        "moves": kernel_moves(settings.max_crossings),
        **tally.as_json(),
    }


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
        raise CatalogueError("the fast builder needs --ends oriented and exactly the paper's moves")
    if runner is not None and not use_fast:
        raise CatalogueError("only the kernel builder runs on a cluster (oriented, paper moves)")
    writer = CatalogueWriter(target, settings)
    t0 = time.perf_counter()
    try:
        if use_fast:
            out = build_fast(settings, writer, progress, runner or local_runner, chunk_states)
        else:
            from knotplan.catalogue.generic import build_generic

            out = build_generic(settings, writer, progress)
        name = "fast" if use_fast else "generic"
        summary = {k: v for k, v in out.items() if k not in ("moves", "knots", "stats")}
        summary["builder"] = name
        writer.commit(
            {
                "builder": name,
                "moves": out["moves"],
                "knots": out["knots"],
                "stats": out["stats"],
                "summary": summary,
            }
        )
    except BaseException:
        writer.abort()
        raise
    return {**summary, "path": str(target), "seconds": round(time.perf_counter() - t0, 3)}
