"""Building a catalogue: the kernel builder (plane, oriented, the paper's moves) and the entry
point :func:`build_catalogue` that picks a builder, holds the lock and commits atomically.

The kernel builder works a crossing level at a time, in chunks of shadows: the
:mod:`~knotplan.catalogue.kernel` makes the level's shadows from the previous level, their
predecessor edges and the cheapest costs of all ``2**n`` masks; closure knot types come from
:mod:`knotplan.knots.fastknot`; the chunk is appended to the level's Parquet file. Only the
previous level's shadows and costs stay in memory.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from knotplan.catalogue import kernel as K
from knotplan.catalogue.store import BuildSettings, CatalogueWriter, default_catalogue_path
from knotplan.catalogue.tally import Progress, Tally
from knotplan.errors import CatalogueError

CHUNK_STATES = 1 << 22  # states per chunk (bounds the memory of one step)
KINDS = ("C_I+", "C_T+", "R_I+")
SIDES = ("l", "r")
TS = (None, "cw", "ccw")
IOS = ("in", "out")


def move_code(kind, side, mark, t, io, k):
    """Packed id of a kernel move (works on numpy arrays)."""
    return kind + 3 * (side + 2 * (mark + 2 * (t + 3 * (io + 2 * k))))


def kernel_moves(max_crossings: int) -> list[tuple[str, str]]:
    """(text, class) for every packed move id up to ``max_crossings`` (unused ids included)."""
    out = []
    size = move_code(0, 0, 0, 0, 0, 2 * max_crossings + 2)
    for code in range(size):
        rest, kind = divmod(code, 3)
        rest, side = divmod(rest, 2)
        rest, mark = divmod(rest, 2)
        rest, t = divmod(rest, 3)
        k, io = divmod(rest, 2)
        name = KINDS[kind]
        sym = ("+", "-")[mark] if kind == K.R_I else ("U", "L")[mark]
        args = [str(k), SIDES[side], sym] + ([TS[t]] if TS[t] else [])
        cls = f"RM_I+({IOS[io]})" if kind == K.R_I else f"CR+({sym},{IOS[io]})"
        out.append((f"{name}({','.join(args)})", cls))
    return out


def cost_tables(settings: BuildSettings) -> tuple[np.ndarray, np.ndarray]:
    c = settings.costs
    cross = np.array([[c(f"CR+({v},{io})") for io in IOS] for v in "UL"], np.float64)
    kink = np.array([c(f"RM_I+({io})") for io in IOS], np.float64)
    return cross, kink


class _Level:
    """A finished level: its shadows, their sorted keys and its flat cost array."""

    def __init__(self, word, eps, outer, cost, state_base: int) -> None:
        self.word, self.eps, self.outer, self.cost = word, eps, outer, cost
        self.state_base = state_base
        keys = K.shadow_keys(word, eps, outer)
        self.order = np.argsort(keys, kind="stable")
        self.sorted_keys = keys[self.order]

    def index_of(self, keys: np.ndarray, valid: np.ndarray) -> np.ndarray:
        pos = np.searchsorted(self.sorted_keys, keys).clip(0, len(self.sorted_keys) - 1)
        if not np.array_equal(self.sorted_keys[pos][valid], keys[valid]):
            raise CatalogueError("kernel build failed: a predecessor shadow is missing")
        return np.where(valid, self.order[pos], 0)


def _chunk(n, sl, word, eps, outer, prev: _Level, tables, tally, namer, first_state, first_shadow):
    """Edges, costs, moves and knots of shadows ``sl`` of level ``n``: (shadow cols, state cols)."""
    w, e, o = word[sl], eps[sl], outer[sl]
    s_count, size = len(w), 1 << n
    edges = K.pred_edges(w, e, o)
    valid = np.arange(n + 2)[None, :] < edges["count"][:, None]
    pred_idx = prev.index_of(edges["key"], valid)
    best = K.cheapest(e, edges, pred_idx, *tables, prev.cost, prev.state_base)
    sh = np.repeat(np.arange(s_count), size)
    rank = best["rank"].astype(np.int64)
    code = move_code(
        edges["kind"][sh, rank].astype(np.int64),
        edges["side"][sh, rank].astype(np.int64),
        best["mark"].astype(np.int64),
        edges["t"][sh, rank].astype(np.int64),
        edges["io"][sh, rank].astype(np.int64),
        edges["k"][sh, rank].astype(np.int64),
    )
    i_out, t_out = K.endpoints_outer(w, e, o)
    knots = _knots(w, e, o, i_out & t_out, tally, namer)
    ids = first_shadow + np.arange(s_count)
    shadows = {
        "id": ids,
        "crossings": np.full(s_count, n, np.int8),
        "word": [bytes(x) for x in w.astype(np.uint8)],
        "eps": [bytes(x) for x in (e > 0).astype(np.uint8)],
        "outer": o,
        "i_outer": i_out,
        "t_outer": t_out,
        "kinks": (w[:, 1:] == w[:, :-1]).sum(axis=1).astype(np.int8),
        "first_state": first_state + np.arange(s_count, dtype=np.int64) * size,
        "states": np.full(s_count, size, np.int32),
    }
    states = {
        "id": first_state + np.arange(s_count * size, dtype=np.int64),
        "shadow": first_shadow + sh,
        "mask": np.tile(np.arange(size, dtype=np.int32), s_count),
        "cost": best["cost"],
        "pred": best["pred"],
        "move": code.astype(np.int32),
        "knot": knots,
    }
    tally.shadow(n, s_count)
    for a in (False, True):
        for b in (False, True):
            hits = int(np.count_nonzero((i_out == a) & (t_out == b)))
            if hits:
                tally.states(n, hits * size, a, b)
    tally.knots_seen(knots.astype(np.int64))
    return shadows, states


def _knots(word, eps, outer, closable, tally: Tally, namer) -> np.ndarray:
    """Knot id per state (-1 where the shadow is not closable), flat in (shadow, mask) order."""
    n = eps.shape[1]
    out = np.full((len(word), 1 << n), -1, np.int16)
    rows = np.nonzero(closable)[0]
    if rows.size:
        ids = namer.shadows(word[rows], eps[rows])
        remap = np.array([tally.knot_index(x) for x in namer.names], np.int16)
        out[rows] = remap[ids]
    return out.ravel()


def build_fast(
    settings: BuildSettings, writer: CatalogueWriter, progress: Progress | None = None
) -> dict:
    """Build a plane oriented catalogue over the paper's moves with the kernel."""
    if settings.max_crossings > K.KEY_MAX_CROSSINGS:
        raise CatalogueError(f"the kernel builder goes to {K.KEY_MAX_CROSSINGS} crossings")
    from knotplan.knots.fastknot import KnotNamer

    tables = cost_tables(settings)
    tally = Tally()
    namer = KnotNamer()
    word, eps = np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8)
    outer = np.zeros(1, np.int16)
    unknot = tally.knot_index("0_1")
    writer.add_shadows(
        {
            "id": [0],
            "crossings": [0],
            "word": [b""],
            "eps": [b""],
            "outer": [0],
            "i_outer": [True],
            "t_outer": [True],
            "kinks": [0],
            "first_state": [0],
            "states": [1],
        }
    )
    writer.add_states(
        0,
        {
            "id": [0],
            "shadow": [0],
            "mask": [0],
            "cost": [0.0],
            "pred": [-1],
            "move": [-1],
            "knot": [unknot],
        },
    )
    tally.shadow(0)
    tally.states(0, 1, True, True)
    tally.knots_seen(np.array([unknot]))
    prev = _Level(word, eps, outer, np.zeros(1), 0)
    states, shadows = 1, 1
    levels = {0: {"shadows": 1, "states": 1, "seconds": 0.0}}
    for n in range(1, settings.max_crossings + 1):
        t0 = time.perf_counter()
        word, eps, outer, _parent = K.children(prev.word, prev.eps, prev.outer)
        s_count, size = len(word), 1 << n
        step = max(1, CHUNK_STATES >> n)
        keep = n < settings.max_crossings
        costs = np.empty(s_count * size if keep else 0)
        for a in range(0, s_count, step):
            sl = slice(a, min(a + step, s_count))
            sh_cols, st_cols = _chunk(
                n, sl, word, eps, outer, prev, tables, tally, namer, states + a * size, shadows + a
            )
            writer.add_shadows(sh_cols)
            writer.add_states(n, st_cols)
            if keep:
                costs[a * size : sl.stop * size] = st_cols["cost"]
            if progress:
                progress(f"{n} crossings", sl.stop, s_count, states + sl.stop * size)
        prev = _Level(word, eps, outer, costs, states)
        states += s_count * size
        shadows += s_count
        levels[n] = {
            "shadows": s_count,
            "states": s_count * size,
            "seconds": round(time.perf_counter() - t0, 3),
        }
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
) -> dict:
    """Build a catalogue into ``path`` (default :func:`default_catalogue_path`); return a summary.

    ``builder`` is ``auto`` (the kernel where it applies), ``fast`` (the kernel) or ``generic``.
    The catalogue appears only when the build completes: until then it is ``PATH.partial`` and
    ``PATH`` is untouched.
    """
    settings.check()
    target = Path(path) if path is not None else default_catalogue_path()
    use_fast = settings.fast if builder == "auto" else builder == "fast"
    if use_fast and not settings.fast:
        raise CatalogueError(
            "the fast builder needs --surface plane --ends oriented and the paper's moves"
        )
    if use_fast and settings.edges:
        use_fast = False  # the kernel does not list every edge; the generic builder does
    writer = CatalogueWriter(target, settings)
    t0 = time.perf_counter()
    try:
        if use_fast:
            out = build_fast(settings, writer, progress)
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
