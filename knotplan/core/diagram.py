"""The string state: an immersed open arc in the plane (outer face marked) or on the sphere.

The model follows ``docs/conventions.md``: tracing the string from its initial endpoint ``I`` to its
terminal endpoint ``T`` meets ``2n`` passages; crossings are numbered by first passage, segments
``1..2n+1`` run between passages. A crossing carries its local orientation ``eps`` (a property of
the shadow) and each passage knows whether it is the upper strand. The rotation system given by
``eps`` fixes the faces on the sphere; in the plane one face is marked as the unbounded one.

Darts (one side of one segment) are plain ints: ``dart = 2*(segment-1) + (0 forward | 1 backward)``;
the face of a dart is the face on its left, so inner faces are walked counter-clockwise and the
outer face clockwise, exactly like the paper's Face List.

>>> d = Diagram.straight()
>>> d.face_list_text()
'F1(1)'
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from knotplan.errors import DiagramError

FORWARD, BACKWARD = 0, 1


def dart(segment: int, forward: bool) -> int:
    """Dart id of ``segment`` (1-based) walked forward or backward."""
    return 2 * (segment - 1) + (FORWARD if forward else BACKWARD)


def dart_segment(d: int) -> int:
    """Segment number (1-based) of a dart."""
    return d // 2 + 1


def dart_forward(d: int) -> bool:
    """True if the dart walks its segment from ``I`` towards ``T``."""
    return d % 2 == FORWARD


def relabel_by_first_passage(word, values) -> tuple[tuple[int, ...], tuple]:
    """Renumber crossing labels ``0..n-1`` in order of first passage, carrying one value per
    label along (``values[label]``); returns (new word, values in the new order)."""
    label: dict[int, int] = {}
    for x in word:
        if x not in label:
            label[x] = len(label)
    ordered = [None] * len(label)
    for x, c in label.items():
        ordered[c] = values[x]
    return tuple(label[x] for x in word), tuple(ordered)


def _next_darts(word: tuple[int, ...], eps: tuple[int, ...]) -> list[int]:
    """Face-walk permutation: the dart that follows each dart with the face kept on the left."""
    m = len(word)  # 2n passages
    nseg = m + 1
    first: list[int] = [-1] * len(eps)
    second: list[int] = [-1] * len(eps)
    for q, c in enumerate(word):
        if first[c] < 0:
            first[c] = q
        else:
            second[c] = q
    # Half-edges at passage q: "in" is the end of segment q+1, "out" the start of segment q+2.
    # Leaving through an "out" half-edge walks that segment forward, through "in" backward.
    # ccw[c] lists the four half-edges counter-clockwise, each as the dart that leaves through it.
    nxt = [0] * (2 * nseg)
    for c in range(len(eps)):
        q1, q2 = first[c], second[c]
        out1, in1 = dart(q1 + 2, True), dart(q1 + 1, False)
        out2, in2 = dart(q2 + 2, True), dart(q2 + 1, False)
        ccw = (out1, out2, in1, in2) if eps[c] > 0 else (out1, in2, in1, out2)
        # The dart arriving through half-edge h is h's reverse (h ^ 1); it is followed by the
        # half-edge clockwise of h (ccw-previous), which keeps the face on the walker's left.
        for i, h in enumerate(ccw):
            nxt[h ^ 1] = ccw[i - 1]
    nxt[dart(nseg, True)] = dart(nseg, False)  # turn round at T
    nxt[dart(1, False)] = dart(1, True)  # turn round at I
    return nxt


@dataclass(frozen=True, slots=True)
class Face:
    """One face: its darts in walking order and its printed entries (``'2b'``, ``'5'``, ...)."""

    darts: tuple[int, ...]
    entries: tuple[tuple[int, int], ...]  # (segment, kind): kind 0 bare end, 1 backward, 2 forward

    def text(self) -> str:
        return ",".join(_entry_text(e) for e in self.entries)


def _entry_text(entry: tuple[int, int]) -> str:
    seg, kind = entry
    return str(seg) if kind == 0 else f"{seg}{'b' if kind == 1 else 'f'}"


def _face_entries(darts: list[int], nseg: int) -> tuple[tuple[int, int], ...]:
    """Printed entries of a face walk: end segments collapse to one bare entry; rotate to min."""
    if nseg == 1:  # straight string: one segment, both ends
        return ((1, 0),)
    last = dart(nseg, True)
    entries: list[tuple[int, int]] = []
    for d in darts:
        seg = dart_segment(d)
        if seg == 1 or seg == nseg:
            # The dangling end segment is written once, where the walk turns round its endpoint.
            if (seg == 1 and d == dart(1, False)) or (seg == nseg and d == last):
                entries.append((seg, 0))
            continue
        entries.append((seg, 2 if dart_forward(d) else 1))
    i = entries.index(min(entries))
    return tuple(entries[i:] + entries[:i])


@dataclass(frozen=True)
class Diagram:
    """An oriented open-string diagram, immutable and hashable.

    ``word[q]`` is the crossing (0-based, numbered by first passage) met at passage ``q``;
    ``over[q]`` says whether that passage is the upper strand; ``eps[c]`` is the local orientation
    of crossing ``c``; ``outer`` is the smallest dart of the outer face, or ``None`` on the sphere.
    Build one with :meth:`straight`, :meth:`from_passages`, the parsers in
    ``knotplan.core.notation``
    or the moves in ``knotplan.core.moves``; equality is equality of these four fields.
    """

    word: tuple[int, ...]
    over: tuple[bool, ...]
    eps: tuple[int, ...]
    outer: int | None = 0

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def straight(cls, surface: str = "plane") -> Diagram:
        """The straight string: no crossings, one face."""
        return cls((), (), (), 0 if surface == "plane" else None)

    @classmethod
    def from_passages(
        cls,
        word: list[int] | tuple[int, ...],
        over: list[bool] | tuple[bool, ...],
        eps: dict[int, int] | list[int] | tuple[int, ...],
        outer_dart: int | None,
    ) -> Diagram:
        """Build from passages with any crossing labels; relabel, check planarity and outer face.

        ``eps`` maps each label to its local orientation; ``outer_dart`` is any dart of the outer
        face (``None`` for the sphere). Raises :class:`DiagramError` if not a planar diagram.
        """
        if len(word) != len(over):
            raise DiagramError("passage data rows have different lengths")
        seen: dict[int, int] = {}
        for lab in word:
            seen[lab] = seen.get(lab, 0) + 1
        bad = sorted(lab for lab, k in seen.items() if k != 2)
        if bad:
            raise DiagramError(f"crossing {bad[0]} is passed {seen[bad[0]]} time(s), not twice")
        eps_map = dict(enumerate(eps)) if not isinstance(eps, dict) else eps
        for lab in seen:
            if eps_map.get(lab) not in (1, -1):
                raise DiagramError(f"crossing {lab} has no local orientation +1/-1")
        new_word, new_eps = relabel_by_first_passage(word, eps_map)
        for c in range(len(new_eps)):
            qs = [q for q, x in enumerate(new_word) if x == c]
            if over[qs[0]] == over[qs[1]]:
                raise DiagramError(
                    f"crossing {c + 1} is {'upper' if over[qs[0]] else 'lower'} on both passages"
                )
        d = cls(new_word, tuple(bool(o) for o in over), new_eps, 0)
        if not d.is_planar:
            raise DiagramError(
                f"not planar: {len(d.faces_raw)} faces where a planar diagram has {d.n + 1}"
            )
        if outer_dart is None:
            return cls(d.word, d.over, d.eps, None)
        if not 0 <= outer_dart < 2 * d.nsegments:
            raise DiagramError(f"outer face dart {outer_dart} out of range")
        return cls(d.word, d.over, d.eps, min(d.face_of_dart(outer_dart).darts))

    # -- basic properties ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of crossings."""
        return len(self.eps)

    @property
    def nsegments(self) -> int:
        return len(self.word) + 1

    @property
    def surface(self) -> str:
        return "sphere" if self.outer is None else "plane"

    @cached_property
    def passages_of(self) -> tuple[tuple[int, int], ...]:
        """For each crossing, its (first, second) passage index."""
        first = [-1] * self.n
        out = [[0, 0] for _ in range(self.n)]
        for q, c in enumerate(self.word):
            if first[c] < 0:
                first[c] = q
                out[c][0] = q
            else:
                out[c][1] = q
        return tuple((a, b) for a, b in out)

    @cached_property
    def signs(self) -> tuple[int, ...]:
        """Crossing signs (right-hand rule): ``eps`` if the first passage is over, else ``-eps``."""
        return tuple(e if self.over[self.passages_of[c][0]] else -e for c, e in enumerate(self.eps))

    @property
    def writhe(self) -> int:
        return sum(self.signs)

    def gauss_word(self) -> str:
        """Crossing numbers along the string, e.g. ``'1 2 3 1 2 3'``."""
        return " ".join(str(c + 1) for c in self.word)

    # -- faces --------------------------------------------------------------------------------
    @cached_property
    def next_dart(self) -> tuple[int, ...]:
        return tuple(_next_darts(self.word, self.eps))

    @cached_property
    def faces_raw(self) -> tuple[tuple[int, ...], ...]:
        """Face walks (darts) in order of their smallest dart."""
        nxt = self.next_dart
        seen = [False] * len(nxt)
        faces = []
        for start in range(len(nxt)):
            if seen[start]:
                continue
            walk = []
            d = start
            while not seen[d]:
                seen[d] = True
                walk.append(d)
                d = nxt[d]
            faces.append(tuple(walk))
        return tuple(faces)

    @cached_property
    def face_index(self) -> tuple[int, ...]:
        """Index into :attr:`faces_raw` of the face on the left of each dart."""
        idx = [0] * len(self.next_dart)
        for i, f in enumerate(self.faces_raw):
            for d in f:
                idx[d] = i
        return tuple(idx)

    @property
    def is_planar(self) -> bool:
        return len(self.faces_raw) == self.n + 1

    def face_of_dart(self, d: int) -> Face:
        walk = self.faces_raw[self.face_index[d]]
        return Face(walk, _face_entries(list(walk), self.nsegments))

    def is_outer(self, d: int) -> bool:
        """True if dart ``d`` bounds the outer face (always False on the sphere)."""
        return self.outer is not None and self.face_index[d] == self.face_index[self.outer]

    @cached_property
    def faces(self) -> tuple[Face, ...]:
        """Faces in the paper's order: inner faces by their printed sequence, the outer face last.

        On the sphere there is no outer face and all faces are sorted alike.
        """
        all_faces = [Face(w, _face_entries(list(w), self.nsegments)) for w in self.faces_raw]
        if self.outer is None:
            return tuple(sorted(all_faces, key=lambda f: f.entries))
        oi = self.face_index[self.outer]
        inner = sorted((f for i, f in enumerate(all_faces) if i != oi), key=lambda f: f.entries)
        return (*inner, all_faces[oi])

    def face_list_text(self) -> str:
        """The Face List as the paper prints it: ``F1(2b,4f) F2(2f,5,3f) F3(1,3b,4b)``."""
        return " ".join(f"F{i + 1}({f.text()})" for i, f in enumerate(self.faces))

    def endpoint_face(self, end: str) -> int:
        """Index into :attr:`faces` of the face holding endpoint ``'I'`` or ``'T'``."""
        d = dart(1, True) if end == "I" else dart(self.nsegments, True)
        target = self.face_index[d]
        for i, f in enumerate(self.faces):
            if self.face_index[f.darts[0]] == target:
                return i
        raise AssertionError("endpoint face not found")

    def endpoint_in_outer(self, end: str) -> bool:
        d = dart(1, True) if end == "I" else dart(self.nsegments, True)
        return self.is_outer(d)

    # -- symmetries ---------------------------------------------------------------------------
    def reversed(self) -> Diagram:
        """The same string traced from the other end (``I`` and ``T`` swap).

        Passages reverse, every ``eps`` flips (first and second passage swap and both directions
        reverse), crossing signs stay. Segment ``k`` becomes ``2n+2-k`` with its direction flipped,
        so the outer face keeps its dart sides.
        """
        m = len(self.word)
        word = self.word[::-1]
        over = self.over[::-1]
        eps = {c: -e for c, e in enumerate(self.eps)}
        outer = None
        if self.outer is not None:
            seg = dart_segment(self.outer)
            outer = dart(m + 2 - seg, not dart_forward(self.outer))
        return Diagram.from_passages(word, over, eps, outer)

    def mirrored(self) -> Diagram:
        """Mirror image through the table plane: every over/under swaps, the shadow stays."""
        return Diagram(self.word, tuple(not o for o in self.over), self.eps, self.outer)

    def on_sphere(self) -> Diagram:
        """Forget the outer face."""
        return self.with_outer(None)

    def with_outer(self, outer_dart: int | None) -> Diagram:
        """The same diagram with the face of ``outer_dart`` as outer face (None: the sphere).

        The face structure does not depend on the outer face, so it is shared, not recomputed.
        """
        outer = None
        if outer_dart is not None:
            outer = min(self.faces_raw[self.face_index[outer_dart]])
        d = Diagram(self.word, self.over, self.eps, outer)
        for key in ("passages_of", "next_dart", "faces_raw", "face_index"):
            if key in self.__dict__:
                d.__dict__[key] = self.__dict__[key]
        return d


def over_of_mask(word: tuple[int, ...], mask: int) -> tuple[bool, ...]:
    """Over/under per passage of the state ``mask`` of a shadow (Gauss word): bit ``c`` says
    crossing ``c``'s first passage is over — the catalogue's and the knot kernel's mask."""
    seen = 0
    out = []
    for c in word:
        bit = bool((mask >> c) & 1)
        out.append(bit if not (seen >> c) & 1 else not bit)
        seen |= 1 << c
    return tuple(out)


def mask_of(word: tuple[int, ...], over: tuple[bool, ...]) -> int:
    """The mask of a state (inverse of :func:`over_of_mask`)."""
    mask, seen = 0, 0
    for c, o in zip(word, over, strict=True):
        if not (seen >> c) & 1:
            mask |= int(o) << c
            seen |= 1 << c
    return mask
