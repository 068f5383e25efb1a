"""Shape operations: the paper's moves, their inverses, Reidemeister II and III.

Every move is a frozen :class:`Move`; :func:`apply_move` checks that it applies and returns the new
state with the move's cost class, or raises :class:`~knotplan.errors.MoveError` saying why not.
Segment numbers always refer to the state *before* the move. The moves and their notation are
documented in ``docs/conventions.md``.

>>> from knotplan.core.diagram import Diagram
>>> from knotplan.core.notation import parse_move
>>> s = apply_move(Diagram.straight(), parse_move("R_I+(1,l,-,ccw)"))
>>> s.cost_class, s.state.face_list_text()
('RM_I+(in)', 'F1(2f) F2(1,2b,3)')
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from knotplan.core.diagram import (
    Diagram,
    dart,
    dart_forward,
    dart_segment,
    relabel_by_first_passage,
)
from knotplan.errors import MoveError

INCREASING = ("R_I+", "C_I+", "C_T+", "R_II+")
DECREASING = ("R_I-", "C_I-", "C_T-", "R_II-")
PAPER_MOVES = ("R_I+", "C_I+", "C_T+")
ALL_KINDS = ("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-", "R_II+", "R_II-", "R_III")


@dataclass(frozen=True, order=True)
class Move:
    """One shape operation in the paper's notation.

    ``segs`` are segment numbers, ``sides`` the ``l``/``r`` parameters, ``mark`` the sign
    (``+``/``-``, for ``R_I+``) or over/under (``U``/``L``, for crosses and ``R_II+``), ``t``
    ``cw``/``ccw`` where the move splits the outer face.
    """

    kind: str
    segs: tuple[int, ...] = ()
    sides: tuple[str, ...] = ()
    mark: str | None = None
    t: str | None = None

    def __str__(self) -> str:
        k = self.kind
        if k in ("C_I-", "C_T-"):
            return k
        if k in ("R_I+", "C_I+", "C_T+"):
            args = [str(self.segs[0]), self.sides[0], str(self.mark)]
        elif k == "R_II+":
            args = [str(self.segs[0]), self.sides[0], str(self.segs[1]), self.sides[1]]
            args.append(str(self.mark))
        else:  # R_I-, R_II-, R_III
            args = [str(s) for s in self.segs]
        if self.t is not None:
            args.append(self.t)
        return f"{k}({','.join(args)})"


@dataclass(frozen=True)
class Step:
    """The result of applying a move: the new state and the move's cost class."""

    move: Move
    state: Diagram
    cost_class: str


#: The refinements :func:`cost_key` adds: a kink move away from the ends, an end's Cross of its
#: own end segment, an end's Cross of the other end's end segment.
INNER, OWN, TAIL = "inner", "own", "tail"


def cost_key(d: Diagram, m: Move, cost_class: str) -> str:
    """The key a cost model prices ``m`` on ``d`` by: ``cost_class``, refined to

    * ``cost_class:inner`` for a kink made on an inner segment (``R_I+(k)``, ``1 < k < n``) or
      removed with its loop between two inner crossings (``R_I-(k)``, ``2 < k < n - 1``), where
      ``n`` is the number of segments;
    * ``cost_class:own`` for an end's Cross over or under its own end segment (``C_I+(1)``,
      ``C_T+(n)``: a kink made by crossing);
    * ``cost_class:tail`` for an end's Cross over or under the other end's end segment
      (``C_I+(n)``, ``C_T+(1)`` with ``n > 1``: the strand crossed is a free tail, not held
      down by a crossing on one side).

    A model that does not price a refinement prices it as the class (``docs/planner.md``).

    >>> from knotplan.core.notation import parse_move
    >>> kinked = apply_move(Diagram.straight(), parse_move("R_I+(1,l,-,ccw)")).state
    >>> cost_key(kinked, parse_move("R_I+(2,r,+,cw)"), "RM_I+(in)")
    'RM_I+(in):inner'
    >>> cost_key(kinked, parse_move("R_I+(1,r,+,cw)"), "RM_I+(in)")
    'RM_I+(in)'
    >>> cost_key(Diagram.straight(), parse_move("C_T+(1,r,U,ccw)"), "CR+(U,out)")
    'CR+(U,out):own'
    >>> cost_key(kinked, parse_move("C_T+(1,r,U,cw)"), "CR+(U,out)")
    'CR+(U,out):tail'
    """
    n = d.nsegments
    seg = m.segs[0] if m.segs else 0
    if (m.kind == "R_I+" and 1 < seg < n) or (m.kind == "R_I-" and 2 < seg < n - 1):
        return f"{cost_class}:{INNER}"
    if (m.kind == "C_I+" and seg == 1) or (m.kind == "C_T+" and seg == n):
        return f"{cost_class}:{OWN}"
    if (m.kind == "C_I+" and seg == n) or (m.kind == "C_T+" and seg == 1):
        return f"{cost_class}:{TAIL}"
    return cost_class


# -- building blocks ------------------------------------------------------------------------------
def _sphere(word: list[int], over: list[bool], eps: dict[int, int]) -> Diagram:
    """Relabel crossings by first passage; no planarity check (callers check what they need)."""
    new_word, new_eps = relabel_by_first_passage(word, eps)
    return Diagram(new_word, tuple(over), new_eps, None)


def _place_outer(d: Diagram, outer_dart: int | None) -> Diagram:
    return d if outer_dart is None else d.with_outer(outer_dart)


def _shift_dart(old: int, inserts: Iterable[tuple[int, int]]) -> int:
    """Image of an old dart after inserting passages: ``inserts`` lists (segment, count).

    Segment 0 stands for "before segment 1" (a new initial tail). The image is the first piece.
    """
    seg = dart_segment(old)
    new = seg + sum(cnt for k, cnt in inserts if k < seg)
    return dart(new, dart_forward(old))


def _kept_outer(before: Diagram, inserts: Iterable[tuple[int, int]]) -> int | None:
    """Outer face of an insertion move that does not split the outer face."""
    if before.outer is None:
        return None
    return _shift_dart(before.outer, list(inserts))


def _outer_after_removal(before: Diagram, removed: set[int], new_seg) -> int | None:
    """Outer face after deleting passages: faces only merge, so any kept outer dart tells.

    ``removed`` holds the segments that vanish; if the outer face had only those, its region
    joins the face across them.
    """
    if before.outer is None:
        return None
    todo = [before.outer]
    seen: set[int] = set()
    while todo:
        face = before.face_of_dart(todo.pop()).darts
        for d in face:
            if dart_segment(d) not in removed:
                return dart(new_seg(dart_segment(d)), dart_forward(d))
        for d in face:
            if d ^ 1 not in seen:
                seen.add(d ^ 1)
                todo.append(d ^ 1)
    raise AssertionError("outer face lost")


def _removal(before: Diagram, gone: set[int]) -> tuple[list[int], list[bool], dict[int, int]]:
    word = [c for q, c in enumerate(before.word) if q not in gone]
    over = [o for q, o in enumerate(before.over) if q not in gone]
    return word, over, dict(enumerate(before.eps))


def _seg_map_after_removal(gone: set[int]):
    def new_seg(s: int) -> int:
        return 1 + sum(1 for q in range(s - 1) if q not in gone)

    return new_seg


def _split_outer(before: Diagram, split_dart: int, t: str | None, move: Move) -> bool:
    """Validate ``t`` for a move that splits the face of ``split_dart``; True if that is outer."""
    if before.outer is None:
        if t is not None:
            raise MoveError(f"{move}: t is meaningless on the sphere (there is no outer face)")
        return False
    outer = before.is_outer(split_dart)
    if outer and t is None:
        raise MoveError(f"{move}: the move splits the outer face, so it needs t (cw or ccw)")
    if not outer and t is not None:
        raise MoveError(f"{move}: t is only given when the move splits the outer face")
    return outer


def _check_seg(d: Diagram, k: int, move: Move) -> None:
    if not 1 <= k <= d.nsegments:
        raise MoveError(f"{move}: segment {k} does not exist (the state has 1..{d.nsegments})")


# -- the moves -------------------------------------------------------------------------------------
def _r1_add(d: Diagram, m: Move) -> Step:
    k, side, s, t = m.segs[0], m.sides[0], m.mark, m.t
    _check_seg(d, k, m)
    face_dart = dart(k, side == "l")
    outer_split = _split_outer(d, face_dart, t, m)
    e = -1 if side == "l" else 1
    sign = 1 if s == "+" else -1
    x = d.n  # fresh label
    word = list(d.word[: k - 1]) + [x, x] + list(d.word[k - 1 :])
    over = list(d.over[: k - 1]) + [sign == e, sign != e] + list(d.over[k - 1 :])
    new = _sphere(word, over, {**dict(enumerate(d.eps)), x: e})
    loop = k + 1
    monogon = dart(loop, side == "l")
    if outer_split:
        outer = dart(loop, False) if t == "ccw" else dart(loop, True)
    else:
        outer = _kept_outer(d, [(k, 2)])
    new = _place_outer(new, outer)
    out = new.outer is not None and new.is_outer(monogon)
    return Step(m, new, f"RM_I+({'out' if out else 'in'})")


def _cross_add(d: Diagram, m: Move) -> Step:
    initial = m.kind == "C_I+"
    k, side, v, t = m.segs[0], m.sides[0], m.mark, m.t
    _check_seg(d, k, m)
    end_dart = dart(1, True) if initial else dart(d.nsegments, True)
    start = dart(k, side == "l")  # the side of segment k the endpoint starts from
    if d.face_index[start] != d.face_index[end_dart]:
        where = "left" if side == "l" else "right"
        raise MoveError(
            f"{m}: segment {k} does not bound the face holding the "
            f"{'initial' if initial else 'terminal'} endpoint on its {where} side"
        )
    outer_split = _split_outer(d, end_dart, t, m)
    e = 1 if side == "r" else -1
    x = d.n
    tail_over = v == "U"
    pre_w, post_w = list(d.word[: k - 1]), list(d.word[k - 1 :])
    pre_o, post_o = list(d.over[: k - 1]), list(d.over[k - 1 :])
    eps = {**dict(enumerate(d.eps)), x: e}
    if initial:
        word = [x] + pre_w + [x] + post_w
        over = [tail_over] + pre_o + [not tail_over] + post_o
        inserts = [(0, 1), (k, 1)]
        left, right = dart(2, False), dart(2, True)  # sides of the endpoint's path
    else:
        word = pre_w + [x] + post_w + [x]
        over = pre_o + [not tail_over] + post_o + [tail_over]
        inserts = [(k, 1)]
        last = d.nsegments + 1  # the piece the endpoint travelled along
        left, right = dart(last, True), dart(last, False)
    new = _sphere(word, over, eps)
    if outer_split:
        outer = right if t == "ccw" else left
    else:
        outer = _kept_outer(d, inserts)
    new = _place_outer(new, outer)
    return Step(m, new, f"CR+({v},{'out' if outer_split else 'in'})")


def _r1_remove(d: Diagram, m: Move) -> Step:
    k = m.segs[0]
    _check_seg(d, k, m)
    if not (2 <= k <= 2 * d.n and d.word[k - 2] == d.word[k - 1]):
        raise MoveError(f"{m}: segment {k} is not the loop of a kink")
    monogon = dart(k, True) if len(d.face_of_dart(dart(k, True)).darts) == 1 else dart(k, False)
    gone = {k - 2, k - 1}
    new_seg = _seg_map_after_removal(gone)
    new = _sphere(*_removal(d, gone))
    new = _place_outer(new, _outer_after_removal(d, {k}, new_seg))
    out = d.outer is not None and d.is_outer(monogon)
    return Step(m, new, f"RM_I-({'out' if out else 'in'})")


def _cross_remove(d: Diagram, m: Move) -> Step:
    initial = m.kind == "C_I-"
    if d.n == 0:
        raise MoveError(f"{m}: the straight string has no crossing to retract through")
    q = 0 if initial else 2 * d.n - 1
    c = d.word[q]
    a, b = d.passages_of[c]
    other = b if initial else a
    gone = {q, other}
    removed = {1} if initial else {d.nsegments}
    if abs(other - q) == 1:  # the end kink's loop vanishes too
        removed.add(2 if initial else d.nsegments - 1)
    new_seg = _seg_map_after_removal(gone)
    new = _sphere(*_removal(d, gone))
    new = _place_outer(new, _outer_after_removal(d, removed, new_seg))
    end = dart(1, True) if initial else dart(new.nsegments, True)
    out = new.outer is not None and new.is_outer(end)
    return Step(m, new, f"CR-({'U' if d.over[q] else 'L'},{'out' if out else 'in'})")


def _r2_add(d: Diagram, m: Move) -> Step:
    (a, b), (da, db), v, t = m.segs, m.sides, m.mark, m.t
    _check_seg(d, a, m)
    _check_seg(d, b, m)
    if a == b:
        raise MoveError(f"{m}: a bigon needs two different segments")
    side_a, side_b = dart(a, da == "l"), dart(b, db == "l")
    if d.face_index[side_a] != d.face_index[side_b]:
        raise MoveError(
            f"{m}: the {'left' if da == 'l' else 'right'} side of segment {a} and the "
            f"{'left' if db == 'l' else 'right'} side of segment {b} do not bound one face"
        )
    outer_split = _split_outer(d, side_a, t, m)
    sa, sb = (1 if da == "l" else -1), (1 if db == "l" else -1)
    x1, x2 = d.n, d.n + 1
    # Along segment a (in the direction with the face on its left) the finger meets x1 then x2;
    # along b (same convention) x2 then x1. Directions give eps (see docs/conventions.md).
    on_a = [x1, x2] if sa > 0 else [x2, x1]
    on_b = [x2, x1] if sb > 0 else [x1, x2]
    e1 = sa * sb if a < b else -sa * sb
    a_over = v == "U"
    ins = {a: (on_a, a_over), b: (on_b, not a_over)}
    word: list[int] = []
    over: list[bool] = []
    for seg in range(1, d.nsegments + 1):
        if seg in ins:
            labels, o = ins[seg]
            word += labels
            over += [o, o]
        if seg <= 2 * d.n:
            word.append(d.word[seg - 1])
            over.append(d.over[seg - 1])
    new = _sphere(word, over, {**dict(enumerate(d.eps)), x1: e1, x2: -e1})
    inserts = [(a, 2), (b, 2)]
    a_new = dart_segment(_shift_dart(dart(a, True), inserts))
    if sa > 0:
        west, east = dart(a_new, True), dart(a_new + 2, True)
    else:
        west, east = dart(a_new + 2, False), dart(a_new, False)
    if outer_split:
        outer = east if t == "ccw" else west
    else:
        outer = _kept_outer(d, inserts)
    new = _place_outer(new, outer)
    return Step(m, new, f"RM_II+({v},{'out' if outer_split else 'in'})")


def _bigon_face(d: Diagram, p: int, q: int) -> tuple[int, ...] | None:
    for dp in (dart(p, True), dart(p, False)):
        face = d.face_of_dart(dp).darts
        if len(face) == 2 and {dart_segment(x) for x in face} == {p, q}:
            return face
    return None


def _r2_remove(d: Diagram, m: Move) -> Step:
    p, q = sorted(m.segs)
    for s in (p, q):
        _check_seg(d, s, m)
    face = _bigon_face(d, p, q) if p != q and p > 1 and q < d.nsegments else None
    if face is None:
        raise MoveError(f"{m}: segments {p} and {q} do not bound a bigon")
    if d.over[p - 2] != d.over[p - 1]:
        raise MoveError(f"{m}: the bigon is alternating (no strand is over at both crossings)")
    if d.outer is not None and d.is_outer(face[0]):
        raise MoveError(f"{m}: the bigon is the outer face; redraw it inner first")
    gone = {p - 2, p - 1, q - 2, q - 1}
    new_seg = _seg_map_after_removal(gone)
    new = _sphere(*_removal(d, gone))
    new = _place_outer(new, _outer_after_removal(d, {p, q}, new_seg))
    return Step(m, new, "RM_II-")


def _triangle_face(d: Diagram, segs: tuple[int, ...]) -> tuple[int, ...] | None:
    s0 = segs[0]
    for d0 in (dart(s0, True), dart(s0, False)):
        face = d.face_of_dart(d0).darts
        if len(face) == 3 and sorted(dart_segment(x) for x in face) == list(segs):
            return face
    return None


def _r3(d: Diagram, m: Move) -> Step:
    segs = tuple(sorted(m.segs))
    for s in segs:
        _check_seg(d, s, m)
    inner = len(set(segs)) == 3 and segs[0] > 1 and segs[-1] < d.nsegments
    face = _triangle_face(d, segs) if inner else None
    if face is None:
        raise MoveError(f"{m}: segments {','.join(map(str, segs))} do not bound a triangle")
    ends = [(d.word[s - 2], d.word[s - 1]) for s in segs]
    if len({c for e in ends for c in e}) != 3:
        raise MoveError(f"{m}: the triangle does not have three distinct crossings")
    if not any(d.over[s - 2] == d.over[s - 1] for s in segs):
        raise MoveError(f"{m}: the triangle is cyclic (no strand is over or under both others)")
    if d.outer is not None and d.is_outer(face[0]):
        raise MoveError(f"{m}: the triangle is the outer face; redraw it inner first")
    word, over = list(d.word), list(d.over)
    for s in segs:
        word[s - 2], word[s - 1] = word[s - 1], word[s - 2]
        over[s - 2], over[s - 1] = over[s - 1], over[s - 2]
    new = _sphere(word, over, dict(enumerate(d.eps)))
    outer = None
    if d.outer is not None:
        outer = next(x for x in d.face_of_dart(d.outer).darts if dart_segment(x) not in segs)
    return Step(m, _place_outer(new, outer), "RM_III")


_APPLY = {
    "R_I+": _r1_add,
    "C_I+": _cross_add,
    "C_T+": _cross_add,
    "R_I-": _r1_remove,
    "C_I-": _cross_remove,
    "C_T-": _cross_remove,
    "R_II+": _r2_add,
    "R_II-": _r2_remove,
    "R_III": _r3,
}


def apply_move(state: Diagram, move: Move) -> Step:
    """Apply ``move`` to ``state``; raise :class:`MoveError` saying why if it does not apply."""
    try:
        fn = _APPLY[move.kind]
    except KeyError:
        raise MoveError(f"unknown move kind {move.kind!r}") from None
    return fn(state, move)


def apply_moves(state: Diagram, moves: Iterable[Move], *, numbered: bool = False) -> list[Step]:
    """Apply moves in order; the list of steps (the last one holds the final state).

    With ``numbered``, an error names the step (``step 2: ...``).
    """
    steps = []
    for i, m in enumerate(moves, 1):
        try:
            step = apply_move(state, m)
        except MoveError as exc:
            if not numbered:
                raise
            raise MoveError(f"step {i}: {exc}") from None
        steps.append(step)
        state = step.state
    return steps


# -- enumeration -----------------------------------------------------------------------------------
def _ts(d: Diagram, split_dart: int) -> tuple[str | None, ...]:
    return ("ccw", "cw") if d.is_outer(split_dart) else (None,)


def candidate_moves(d: Diagram, kinds: Iterable[str] = ALL_KINDS) -> Iterator[Move]:
    """Every move of the given kinds that applies to ``d``, in a fixed order."""
    kinds = tuple(kinds)
    nseg = d.nsegments
    if "R_I+" in kinds:
        for k in range(1, nseg + 1):
            for side in ("l", "r"):
                for t in _ts(d, dart(k, side == "l")):
                    for s in ("+", "-"):
                        yield Move("R_I+", (k,), (side,), s, t)
    for kind, end in (("C_I+", dart(1, True)), ("C_T+", dart(nseg, True))):
        if kind not in kinds:
            continue
        face = d.face_index[end]
        for k in range(1, nseg + 1):
            for side in ("l", "r"):
                if d.face_index[dart(k, side == "l")] != face:
                    continue
                for t in _ts(d, end):
                    for v in ("U", "L"):
                        yield Move(kind, (k,), (side,), v, t)
    if "R_I-" in kinds:
        for k in range(2, 2 * d.n + 1):
            if d.word[k - 2] == d.word[k - 1]:
                yield Move("R_I-", (k,))
    if d.n > 0:
        for kind in ("C_I-", "C_T-"):
            if kind in kinds:
                yield Move(kind)
    if "R_II+" in kinds:
        for walk in d.faces_raw:
            for xa in walk:
                for xb in walk:
                    a, b = dart_segment(xa), dart_segment(xb)
                    if a == b:
                        continue
                    sa = "l" if dart_forward(xa) else "r"
                    sb = "l" if dart_forward(xb) else "r"
                    for t in _ts(d, xa):
                        for v in ("U", "L"):
                            yield Move("R_II+", (a, b), (sa, sb), v, t)
    if "R_II-" in kinds or "R_III" in kinds:
        for walk in d.faces_raw:
            segs = tuple(sorted(dart_segment(x) for x in walk))
            if len(walk) == 2 and "R_II-" in kinds and segs[0] != segs[1]:
                m = Move("R_II-", segs)
            elif len(walk) == 3 and "R_III" in kinds and len(set(segs)) == 3:
                m = Move("R_III", segs)
            else:
                continue
            try:
                apply_move(d, m)
            except MoveError:
                continue
            yield m


def count_moves(d: Diagram, kinds: Iterable[str] = ALL_KINDS) -> int:
    """``len(list(candidate_moves(d, kinds)))`` without listing the R_II+ moves one by one.

    R_II+ pairs two darts of one face on different segments, with a mark (U/L) and, in the
    outer face, a turn (cw/ccw): their number is read off the face sizes in O(segments).
    """
    kinds = tuple(kinds)
    n = sum(1 for _ in candidate_moves(d, tuple(k for k in kinds if k != "R_II+")))
    if "R_II+" not in kinds:
        return n
    for walk in d.faces_raw:
        per_seg: dict[int, int] = {}
        for x in walk:
            per_seg[dart_segment(x)] = per_seg.get(dart_segment(x), 0) + 1
        pairs = len(walk) ** 2 - sum(c * c for c in per_seg.values())
        n += pairs * 2 * len(_ts(d, walk[0]))
    return n


def preview(d: Diagram, m: Move) -> tuple[str, int]:
    """Cost class and crossing count of ``apply_move(d, m)``, read off ``d`` alone.

    Searches use it to price a move before building its result; ``m`` must be legal (as listed
    by :func:`candidate_moves`).
    """
    k = m.kind
    outer = d.outer is not None
    if k == "R_I+":
        seg, side = m.segs[0], m.sides[0]
        big = outer and d.is_outer(dart(seg, side == "l")) and (side == "l") == (m.t == "cw")
        return f"RM_I+({'out' if big else 'in'})", d.n + 1
    if k in ("C_I+", "C_T+"):
        end = dart(1, True) if k == "C_I+" else dart(d.nsegments, True)
        return f"CR+({m.mark},{'out' if d.is_outer(end) else 'in'})", d.n + 1
    if k == "R_II+":
        side_a = dart(m.segs[0], m.sides[0] == "l")
        return f"RM_II+({m.mark},{'out' if d.is_outer(side_a) else 'in'})", d.n + 2
    if k == "R_I-":
        seg = m.segs[0]
        monogon = dart(seg, d.eps[d.word[seg - 1]] < 0)
        return f"RM_I-({'out' if d.is_outer(monogon) else 'in'})", d.n - 1
    if k in ("C_I-", "C_T-"):
        q, seg = (0, 2) if k == "C_I-" else (2 * d.n - 1, 2 * d.n)
        out = d.is_outer(dart(seg, True)) or d.is_outer(dart(seg, False))
        return f"CR-({'U' if d.over[q] else 'L'},{'out' if out else 'in'})", d.n - 1
    if k == "R_II-":
        return "RM_II-", d.n - 2
    return "RM_III", d.n


def parse_kinds(
    text: str | Iterable[str] | None, default: tuple[str, ...] = ALL_KINDS
) -> tuple[str, ...]:
    """Move kinds from a comma list (``"R_I-,C_I-"``) or a sequence; ``default`` when empty.

    Raises :class:`MoveError` naming the first unknown kind.

    >>> parse_kinds("R_I+, C_T+")
    ('R_I+', 'C_T+')
    """
    if not text:
        return default
    items = text.split(",") if isinstance(text, str) else list(text)
    kinds = tuple(k.strip() for k in items if k.strip())
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad:
        raise MoveError(f"unknown move kind {bad[0]!r} (known: {', '.join(ALL_KINDS)})")
    return kinds or default


def legal_steps(d: Diagram, kinds: Iterable[str] = ALL_KINDS) -> list[Step]:
    """Every legal move of ``d`` with its result and cost class, in a fixed order."""
    return [apply_move(d, m) for m in candidate_moves(d, kinds)]


def mirror_move(d: Diagram, m: Move) -> Move:
    """The move on ``d.reversed()`` that does what ``m`` does on ``d`` (the same motion, with
    the string traced from its other end): ``apply_move(d.reversed(), mirror_move(d, m))`` is
    ``apply_move(d, m)`` reversed. Found among the candidate moves of the mirrored kind."""
    step = apply_move(d, m)
    want = step.state.reversed()
    kind = {"C_I+": "C_T+", "C_T+": "C_I+", "C_I-": "C_T-", "C_T-": "C_I-"}.get(m.kind, m.kind)
    r = d.reversed()
    first = _mirror_guesses(d, m, kind)
    for cand in (*first, *candidate_moves(r, (kind,))):
        try:
            got = apply_move(r, cand)
        except MoveError:
            continue
        if got.state == want and got.cost_class == step.cost_class:
            return cand
    raise MoveError(f"no mirror of {m} on the reversed string")  # pragma: no cover


def _mirror_guesses(d: Diagram, m: Move, kind: str) -> tuple[Move, ...]:
    """The likely mirrors of ``m`` (segment k read from the other end is ``nseg + 1 - k``,
    with its left and right swapped), tried before the full candidate list."""
    nseg = d.nsegments
    segs = tuple(nseg + 1 - k for k in m.segs)
    if m.kind in ("R_II-", "R_III"):
        segs = tuple(sorted(segs))
    sides = tuple("r" if x == "l" else "l" for x in m.sides)
    turns = (m.t,) if m.t is None else (m.t, "cw" if m.t == "ccw" else "ccw")
    return tuple(Move(kind, segs, sides, m.mark, t) for t in turns)


def inverse_kind(kind: str) -> str:
    """The kind that undoes ``kind`` (``R_III`` undoes itself)."""
    pairs = {"R_I+": "R_I-", "C_I+": "C_I-", "C_T+": "C_T-", "R_II+": "R_II-", "R_III": "R_III"}
    pairs.update({v: k for k, v in pairs.items()})
    return pairs[kind]


def undoing_moves(before: Diagram, step: Step) -> list[Move]:
    """The moves that take ``step.state`` back to ``before`` (a move followed by one of these is
    the identity). Increasing moves have one inverse by formula; decreasing ones are matched."""
    m, after = step.move, step.state
    if m.kind == "R_I+":
        return [Move("R_I-", (m.segs[0] + 1,))]
    if m.kind in ("C_I+", "C_T+"):
        return [Move(inverse_kind(m.kind))]
    if m.kind == "R_II+":
        inserts = [(m.segs[0], 2), (m.segs[1], 2)]
        mids = sorted(dart_segment(_shift_dart(dart(s, True), inserts)) + 1 for s in m.segs)
        return [Move("R_II-", tuple(mids))]
    if m.kind == "R_III":
        return [m]
    return forward_moves(after, before, inverse_kind(m.kind), m)


def forward_moves(pred: Diagram, target: Diagram, kind: str, undo: Move) -> list[Move]:
    """The moves of ``kind`` that take ``pred`` to ``target``, given ``undo`` (target -> pred).

    Parameters are read off the crossing that ``undo`` removed; only ``t`` is tried both ways.
    """
    t_opts: tuple[str | None, ...] = (None, "ccw", "cw")
    if kind == "R_I+":
        k = undo.segs[0] - 1
        c = target.word[k - 1]
        side = "l" if target.eps[c] < 0 else "r"
        s = "+" if target.signs[c] > 0 else "-"
        cands = [Move("R_I+", (k,), (side,), s, t) for t in t_opts]
    elif kind in ("C_I+", "C_T+"):
        last = 0 if kind == "C_I+" else len(target.word) - 1
        c = target.word[last]
        a, b = target.passages_of[c]
        k = b if kind == "C_I+" else a + 1
        side = "r" if target.eps[c] > 0 else "l"
        v = "U" if target.over[last] else "L"
        cands = [Move(kind, (k,), (side,), v, t) for t in t_opts]
    elif kind == "R_III":
        cands = [undo]
    else:
        cands = list(candidate_moves(pred, [kind]))
    found = []
    for m in cands:
        try:
            if apply_move(pred, m).state == target:
                found.append(m)
        except MoveError:
            continue
    return found
