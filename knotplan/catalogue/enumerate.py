"""Fast catalogue builder for the plane, oriented ends and the paper's moves (R_I+, C_I+, C_T+).

Work is done per *shadow* (a diagram without over/under; represented with every first passage
over) and expanded to the ``2**n`` over/under choices with numpy. Bit ``c`` of a mask says whether
crossing ``c``'s first passage is over.

* **States.** Every n-crossing plane diagram has exactly one parent by ``C_I-``, so the legal
  ``C_I+(.., U, ..)`` moves of all (n-1)-crossing shadows give every n-crossing shadow once.
* **Costs.** The paper's moves each add one crossing, so the minimum cost from straight is a
  layered DP. For each shadow its predecessors are found by the inverse moves (``C_I-``, ``C_T-``,
  ``R_I-`` at every kink). Each removes one crossing ``c``: the predecessor's mask is the mask with
  bit ``c`` deleted, and the forward move's mark (``v`` or ``s``) and so its cost depend on bit
  ``c`` only. The forward move's other parameters (``k``, ``d``, ``t``, in/out) are read off the
  shadow; ``tests/test_catalogue.py`` checks with :func:`~knotplan.core.moves.apply_move` that each
  predecessor goes to the state by the recorded move.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from knotplan.catalogue.store import BuildSettings, CatalogueWriter, Progress, shadow_row
from knotplan.core.diagram import Diagram, dart
from knotplan.core.moves import Move, apply_move, candidate_moves
from knotplan.core.notation import format_code, pdata_text
from knotplan.errors import CatalogueError

CHUNK = 1024  # shadows per vectorised batch
FORK_MIN = 200  # parents needed before a level is worth a producer process


@dataclass(frozen=True)
class PredEdge:
    """One way to reach a shadow: from predecessor shadow ``pred`` by adding crossing ``c``.

    Index ``b`` of ``moves``/``classes`` is for states whose bit ``c`` is ``b``.
    """

    pred: int
    c: int
    moves: tuple[str, str]
    classes: tuple[str, str]


def _key(d: Diagram) -> tuple:
    return (d.word, d.eps, d.outer)


def _removed(s: Diagram, gone: tuple[int, int], lost: set[int]) -> tuple:
    """Key of the shadow left when passages ``gone`` (one crossing) are deleted from ``s``.

    ``lost`` holds the segments that vanish. Same result as the inverse moves in
    :mod:`knotplan.core.moves` (checked in the tests), without building printed face entries.
    """
    a, b = gone
    word = s.word[:a] + s.word[a + 1 : b] + s.word[b + 1 :]
    c = s.word[a]
    word = tuple(x - (x > c) for x in word)  # first-passage order of the others is kept
    eps = s.eps[:c] + s.eps[c + 1 :]
    over = tuple(x not in word[:q] for q, x in enumerate(word))
    pred = Diagram(word, over, eps, 0)
    # any dart of the outer face that survives tells the new outer face; if none does, the
    # outer face merges with its neighbours across the vanishing segments
    seen, todo = set(), [s.outer]
    while todo:
        walk = s.faces_raw[s.face_index[todo.pop()]]
        for d in walk:
            seg = d // 2 + 1
            if seg not in lost:
                new = seg - (seg - 1 > a) - (seg - 1 > b)
                return word, eps, min(pred.faces_raw[pred.face_index[2 * (new - 1) + d % 2]])
        for d in walk:
            if d ^ 1 not in seen:
                seen.add(d ^ 1)
                todo.append(d ^ 1)
    raise AssertionError("outer face lost")


def _t(d: Diagram, seg: int, ccw_dart: int) -> str | None:
    """``t`` of the move that created segment ``seg``: given iff that piece touches the outer
    face (the split face was outer); ``ccw`` iff ``ccw_dart`` is on the outer face."""
    if not (d.is_outer(dart(seg, True)) or d.is_outer(dart(seg, False))):
        return None
    return "ccw" if d.is_outer(ccw_dart) else "cw"


def _move_text(kind: str, k: int, side: str, mark: str, t: str | None) -> str:
    return str(Move(kind, (k,), (side,), mark, t))


def shadow_edges(s: Diagram, parent: int, prev_keys: dict[tuple, int]) -> list[PredEdge]:
    """Every (predecessor shadow, forward move) pair reaching shadow ``s`` by one paper move.

    ``parent`` is the ``C_I-`` predecessor's index (known from the generation tree); the others
    are looked up in ``prev_keys`` (shadow key -> index in the previous level).
    """
    n = s.n
    edges = []
    # C_I+: crossing 0; its second passage is at index k = segment the endpoint crossed.
    b = s.passages_of[0][1]
    side = "r" if s.eps[0] > 0 else "l"
    t = _t(s, 2, dart(2, True))
    io = "out" if t else "in"
    moves = (_move_text("C_I+", b, side, "L", t), _move_text("C_I+", b, side, "U", t))
    edges.append(PredEdge(parent, 0, moves, (f"CR+(L,{io})", f"CR+(U,{io})")))
    # C_T+: the crossing of the last passage; the tail passage is its second one.
    c = s.word[-1]
    k = s.passages_of[c][0] + 1
    side = "r" if s.eps[c] > 0 else "l"
    last = 2 * n
    t = _t(s, last, dart(last, False))
    io = "out" if t else "in"
    a = s.passages_of[c][0]
    lost = {last + 1} | ({last} if a == last - 2 else set())
    pred = prev_keys[_removed(s, (a, last - 1), lost)]
    moves = (_move_text("C_T+", k, side, "U", t), _move_text("C_T+", k, side, "L", t))
    edges.append(PredEdge(pred, c, moves, (f"CR+(U,{io})", f"CR+(L,{io})")))
    # R_I+: every kink (two consecutive passages of one crossing).
    for j in range(2 * n - 1):
        c = s.word[j]
        if s.word[j + 1] != c:
            continue
        loop = j + 2
        side = "l" if s.eps[c] < 0 else "r"
        t = _t(s, loop, dart(loop, False))
        io = "out" if s.is_outer(dart(loop, side == "l")) else "in"
        pred = prev_keys[_removed(s, (j, j + 1), {loop})]
        # sign = eps if the first passage is over (bit 1), else -eps
        marks = ("-", "+") if s.eps[c] > 0 else ("+", "-")
        edges.append(
            PredEdge(
                pred,
                c,
                (
                    _move_text("R_I+", j + 1, side, marks[0], t),
                    _move_text("R_I+", j + 1, side, marks[1], t),
                ),
                (f"RM_I+({io})",) * 2,
            )
        )
    return edges


@dataclass(frozen=True)
class ShadowInfo:
    """All a batch needs of one shadow, cheap to pickle: the shadow without cached faces, its
    shadows-table row (id left out), the outer-face entry of its code, its predecessors, and
    the closure knot type per mask when both ends are outer (else None)."""

    shadow: Diagram
    row: tuple
    outer_entry: str
    edges: tuple[PredEdge, ...]
    knots: tuple[str, ...] | None


def shadow_info(s: Diagram, parent: int, prev_keys: dict[tuple, int]) -> ShadowInfo:
    row = shadow_row(0, s)[1:]
    bare = Diagram(s.word, s.over, s.eps, s.outer)
    return ShadowInfo(
        bare,
        row,
        s.faces[-1].text().split(",")[0],
        tuple(shadow_edges(s, parent, prev_keys)),
        tuple(knot_names(bare)) if row[4] and row[6] else None,
    )


def children(p: Diagram) -> list[Diagram]:
    """The shadows made from ``p`` by ``C_I+`` (one per legal k, d, t; v fixed to U)."""
    return [apply_move(p, m).state for m in candidate_moves(p, ("C_I+",)) if m.mark == "U"]


# -- text of many states at once ---------------------------------------------------------------
def _bits(masks: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return (masks[None, :, None] >> idx[:, None, :]) & 1


def state_texts(
    shadows: list[Diagram],
    outer_entries: list[str] | None = None,
) -> tuple[list[str], list[str]]:
    """Codes and P-data texts of every state of the given n-crossing shadows, in (shadow, mask)
    order. Vectorised for n <= 9 (one-digit crossing numbers); plain per state beyond.
    ``outer_entries`` (the code's last field per shadow) saves computing the faces."""
    n = shadows[0].n
    m_count = 1 << n
    masks = np.arange(m_count, dtype=np.int64)
    if n > 9:  # pragma: no cover - far beyond any buildable catalogue
        codes, pds = [], []
        for s in shadows:
            for m in range(m_count):
                d = with_mask(s, m)
                codes.append(format_code(d))
                pds.append(pdata_text(d))
        return codes, pds
    word = np.array([s.word for s in shadows], dtype=np.int64)  # (S, 2n)
    eps = np.array([s.eps for s in shadows], dtype=np.int64)  # (S, n)
    first = np.zeros_like(word, dtype=bool)
    for i, s in enumerate(shadows):
        for a, _b in s.passages_of:
            first[i, a] = True
    bit_q = _bits(masks, word)  # (S, M, 2n)
    over = np.where(first[:, None, :], bit_q, 1 - bit_q).astype(bool)
    crossing_idx = np.broadcast_to(np.arange(n), eps.shape)
    sign_c = eps[:, None, :] * (2 * _bits(masks, crossing_idx) - 1)  # (S, M, n)
    sign_q = np.take_along_axis(sign_c, np.broadcast_to(word[:, None, :], over.shape), axis=2)
    ul = np.where(over, ord("U"), ord("L")).astype(np.uint8)
    pm = np.where(sign_c > 0, ord("+"), ord("-")).astype(np.uint8)
    digit = (word + ord("1")).astype(np.uint8)
    S, M, Q = len(shadows), m_count, 2 * n
    # code: "po:" + (digit UL)*2n + ":" + signs + ":" + outer entry (zero padded, numpy strips)
    if outer_entries is None:
        outer_entries = [s.faces[-1].text().split(",")[0] for s in shadows]
    suffix = [x.encode() for x in outer_entries]
    width = 5 + 5 * n + max(len(x) for x in suffix)
    code = np.zeros((S, M, width), dtype=np.uint8)
    code[:, :, 0:3] = np.frombuffer(b"po:", dtype=np.uint8)
    code[:, :, 3 : 3 + 2 * Q : 2] = digit[:, None, :]
    code[:, :, 4 : 4 + 2 * Q : 2] = ul
    code[:, :, 3 + 2 * Q] = ord(":")
    code[:, :, 4 + 2 * Q : 4 + 2 * Q + n] = pm
    code[:, :, 4 + 2 * Q + n] = ord(":")
    for i, sfx in enumerate(suffix):
        code[i, :, 5 + 2 * Q + n : 5 + 2 * Q + n + len(sfx)] = np.frombuffer(sfx, dtype=np.uint8)
    # P-data: "1 2 .. 2n; w w ..; s s ..; U L ..; v v .."
    row1 = " ".join(str(q + 1) for q in range(Q)).encode()
    r = 4 * n - 1  # length of a one-char-per-passage row
    start = [len(row1) + 2 + i * (r + 2) for i in range(4)]
    pd = np.full((S, M, start[3] + r), ord(" "), dtype=np.uint8)
    pd[:, :, : len(row1)] = np.frombuffer(row1, dtype=np.uint8)
    for st in start:
        pd[:, :, st - 2] = ord(";")
    value = (ord("1") + 2 * (sign_q > 0) + (~over)).astype(np.uint8)
    for st, row in zip(
        start,
        (
            np.broadcast_to(digit[:, None, :], ul.shape),
            np.where(sign_q > 0, ord("+"), ord("-")),
            ul,
            value,
        ),
        strict=True,
    ):
        pd[:, :, st : st + 2 * Q : 2] = row
    codes = code.reshape(S * M, width).view(f"S{width}").ravel().astype(f"U{width}").tolist()
    pl = pd.shape[2]
    pds = pd.reshape(S * M, pl).view(f"S{pl}").ravel().astype(f"U{pl}").tolist()
    return codes, pds


def with_mask(s: Diagram, mask: int) -> Diagram:
    """The state of shadow ``s`` whose crossing ``c`` has its first passage over iff bit ``c``."""
    first = {a for a, _b in s.passages_of}
    over = tuple(
        bool((mask >> c) & 1) if q in first else not (mask >> c) & 1 for q, c in enumerate(s.word)
    )
    return Diagram(s.word, over, s.eps, s.outer)


def knot_names(s: Diagram) -> list[str]:
    """Closure knot type of every mask of a shadow with both ends outer (mirror pairs shared)."""
    from knotplan.knots.invariants import knot_type

    m_count = 1 << s.n
    full = m_count - 1
    out: list[str] = [""] * m_count
    for m in range(m_count):
        if out[m]:
            continue
        d = with_mask(s, m)
        k = knot_type(d.word, d.over, d.signs)
        out[m] = k.name if k else "unknown"
        out[m ^ full] = k.mirror_name if k else "unknown"
    return out


# -- the builder -------------------------------------------------------------------------------
def _pred_mask(masks: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Delete bit ``c`` (per row) from every mask."""
    low = (1 << c) - 1
    return (masks & low) | ((masks >> (c + 1)) << c)


@dataclass
class _Level:
    """What the next level needs of a finished one."""

    shadows: list[Diagram]
    keys: dict[tuple, int]
    cost: np.ndarray  # (S, 2**n)
    base: int  # id of its first state
    shadow_base: int


def _process_chunk(
    n: int,
    chunk: list[ShadowInfo],
    prev: _Level,
    base: int,
    shadow_base: int,
    settings: BuildSettings,
    writer: CatalogueWriter,
) -> np.ndarray:
    """Costs, predecessors, texts and knot types of a batch of n-crossing shadows; write them."""
    costs = settings.costs
    m_count = 1 << n
    masks = np.arange(m_count, dtype=np.int64)
    owner, pred, cbit, c0, c1 = [], [], [], [], []
    move_txt, class_txt = [], []
    rank = []
    for i, info in enumerate(chunk):
        for r, e in enumerate(info.edges):
            owner.append(i)
            rank.append(r)
            pred.append(e.pred)
            cbit.append(e.c)
            c0.append(costs(e.classes[0]))
            c1.append(costs(e.classes[1]))
            move_txt.extend(e.moves)
            class_txt.extend(e.classes)
    owner_a, rank_a = np.array(owner), np.array(rank)
    pred_a, c_a = np.array(pred, dtype=np.int64), np.array(cbit, dtype=np.int64)
    pmask = _pred_mask(masks[None, :], c_a[:, None])  # (E, M)
    bit = (masks[None, :] >> c_a[:, None]) & 1
    step = np.where(bit == 1, np.array(c1)[:, None], np.array(c0)[:, None])
    cand = prev.cost[pred_a[:, None], pmask] + step
    best = np.full((len(chunk), m_count), np.inf)
    arg = np.zeros((len(chunk), m_count), dtype=np.int64)
    for r in range(rank_a.max() + 1):
        sel = np.nonzero(rank_a == r)[0]
        o = owner_a[sel]
        better = cand[sel] < best[o]
        best[o] = np.where(better, cand[sel], best[o])
        arg[o] = np.where(better, sel[:, None], arg[o])
    rows_m = np.broadcast_to(masks, arg.shape)
    half = m_count >> 1
    pred_id = prev.base + pred_a[arg] * half + pmask[arg, rows_m]
    pick = 2 * arg + bit[arg, rows_m]
    moves = np.array(move_txt, dtype=object)[pick].ravel().tolist()
    classes = np.array(class_txt, dtype=object)[pick].ravel().tolist()
    codes, pds = state_texts([x.shadow for x in chunk], [x.outer_entry for x in chunk])
    knots: list[str | None] = []
    for x in chunk:
        knots.extend(x.knots if x.knots is not None else [None] * m_count)
    total = len(chunk) * m_count
    sids = np.repeat(np.arange(shadow_base, shadow_base + len(chunk)), m_count).tolist()
    writer.add_shadows((shadow_base + i, *x.row) for i, x in enumerate(chunk))
    writer.add_states(
        zip(
            range(base, base + total),
            codes,
            sids,
            [n] * total,
            pds,
            best.ravel().tolist(),
            pred_id.ravel().tolist(),
            moves,
            classes,
            knots,
            strict=True,
        )
    )
    if settings.edges:
        dst = base + owner_a[:, None] * m_count + masks[None, :]
        src = prev.base + pred_a[:, None] * half + pmask
        pick_e = 2 * np.arange(len(owner))[:, None] + bit
        writer.add_edges(
            zip(
                src.ravel().tolist(),
                dst.ravel().tolist(),
                np.array(move_txt, dtype=object)[pick_e].ravel().tolist(),
                np.array(class_txt, dtype=object)[pick_e].ravel().tolist(),
                step.ravel().tolist(),
                strict=True,
            )
        )
    return best


def _batches(prev: _Level, size: int) -> Iterator[tuple[int, list[ShadowInfo]]]:
    """(parents done, shadow batch) in order: children of ``prev``'s shadows with their data."""
    batch: list[ShadowInfo] = []
    last = len(prev.shadows) - 1
    for pi, p in enumerate(prev.shadows):
        batch.extend(shadow_info(s, pi, prev.keys) for s in children(p))
        if batch and (len(batch) >= size or pi == last):
            yield pi + 1, batch
            batch = []


def _produce(prev: _Level, size: int, conn, parent_end) -> None:
    """Producer process: send every batch, then None.

    The fork also copied the parent's read end; closing it here means a parent that dies
    (even by SIGKILL) leaves no reader, so the next send fails and this process ends.
    """
    parent_end.close()
    for item in _batches(prev, size):
        conn.send(item)
    conn.send(None)
    conn.close()


def _forked_batches(prev: _Level, size: int) -> Iterator[tuple[int, list[ShadowInfo]]]:
    """:func:`_batches` computed in a forked process, so shadow work overlaps the numpy/SQLite
    work of the main process (two cores)."""
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_produce, args=(prev, size, send, recv), daemon=True)
    proc.start()
    send.close()
    try:
        while True:
            try:
                item = recv.recv()
            except EOFError:
                raise CatalogueError("catalogue build failed: the producer process died") from None
            if item is None:
                break
            yield item
    finally:
        recv.close()
        if proc.is_alive():
            proc.terminate()
        proc.join()


def _build_level(
    n: int,
    prev: _Level,
    states: int,
    shadow_base: int,
    settings: BuildSettings,
    writer: CatalogueWriter,
    progress: Progress | None,
    fork: bool,
) -> _Level:
    """Generate, cost and store every n-crossing state from the finished level ``prev``."""
    keep = n < settings.max_crossings  # the last level is streamed, not kept
    level = _Level([], {}, np.zeros((0, 1 << n)), states, shadow_base)
    parts: list[np.ndarray] = []
    count = 0
    source = _forked_batches if fork and len(prev.shadows) >= FORK_MIN else _batches
    for done, batch in source(prev, CHUNK):
        if keep:
            for x in batch:
                level.keys[_key(x.shadow)] = len(level.shadows)
                level.shadows.append(x.shadow)
        parts.append(
            _process_chunk(
                n, batch, prev, states + (count << n), shadow_base + count, settings, writer
            )
        )
        count += len(batch)
        if progress:
            progress(f"{n} crossings", done, len(prev.shadows), states + (count << n))
    if parts:
        level.cost = np.concatenate(parts)
    return level


def build_fast(
    settings: BuildSettings,
    writer: CatalogueWriter,
    progress: Progress | None = None,
    fork: bool | None = None,
) -> dict:
    """Build a plane oriented catalogue over the paper's moves; see the module docstring.

    ``fork`` (default: when there are two or more CPUs) moves the per-shadow work of the big
    levels into a producer process.
    """
    if fork is None:
        fork = (os.cpu_count() or 1) > 1
    straight = Diagram.straight()
    writer.add_shadows([shadow_row(0, straight)])
    writer.add_states(
        [(0, format_code(straight), 0, 0, pdata_text(straight), 0.0, None, None, None, "0_1")]
    )
    prev = _Level([straight], {_key(straight): 0}, np.zeros((1, 1)), 0, 0)
    states, shadows = 1, 1
    per_level = {0: {"shadows": 1, "states": 1, "seconds": 0.0}}
    for n in range(1, settings.max_crossings + 1):
        t0 = time.perf_counter()
        prev = _build_level(n, prev, states, shadows, settings, writer, progress, fork)
        count = len(prev.cost)
        states += count << n
        shadows += count
        per_level[n] = {
            "shadows": count,
            "states": count << n,
            "seconds": round(time.perf_counter() - t0, 3),
        }
    return {"states": states, "shadows": shadows, "levels": per_level}
