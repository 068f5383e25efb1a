"""The paper's notations as text: moves, P-data, Face List; and knotplan's state code.

Parsers raise :class:`~knotplan.errors.NotationError` (or :class:`DiagramError` for data that
parses but is no diagram) with a one-line message naming what is wrong.

>>> d = from_pdata("1 2 3 4 5 6; 1 2 3 1 2 3; - - - - - -; U L U L U L; 1 2 1 2 1 2",
...                "F1(2b,5f) F2(2f,6f,4f) F3(3f,6b) F4(1,4b,7,3b,5b)")
>>> d.gauss_word()
'1 2 3 1 2 3'
"""

from __future__ import annotations

import re

from knotplan.core.diagram import Diagram, dart
from knotplan.core.moves import Move
from knotplan.errors import DiagramError, NotationError
from knotplan.inputs import NUMBER, bounded_int, clip
from knotplan.limits import MAX_NOTATION_CHARS, MAX_STATE_CROSSINGS

# -- moves -----------------------------------------------------------------------------------------
_MOVE_RE = re.compile(
    r"^\s*(R_I\+|R_I-|C_I\+|C_T\+|C_I-|C_T-|R_II\+|R_II-|R_III)\s*(\((.*)\))?\s*$"
)
_ARITY = {
    "R_I+": "k d s [t]",
    "C_I+": "k d v [t]",
    "C_T+": "k d v [t]",
    "R_I-": "k",
    "C_I-": "",
    "C_T-": "",
    "R_II+": "a da b db v [t]",
    "R_II-": "a b",
    "R_III": "a b c",
}


def _seg(text: str, move: str) -> int:
    return bounded_int(text, f"{move}: segment number")


def _bounded_text(text: str, what: str) -> str:
    """``text`` if it is a string no longer than MAX_NOTATION_CHARS."""
    if not isinstance(text, str):
        raise NotationError(f"{what} must be text, got {type(text).__name__}")
    if len(text) > MAX_NOTATION_CHARS:
        raise NotationError(
            f"{what} is {len(text):,} characters, more than the limit of {MAX_NOTATION_CHARS:,}"
        )
    return text


def _pick(text: str, allowed: tuple[str, ...], what: str, move: str) -> str:
    if text not in allowed:
        raise NotationError(
            f"{move}: {what} must be one of {'/'.join(allowed)}, got {clip(text)!r}"
        )
    return text


def parse_move(text: str) -> Move:
    """Parse one move such as ``R_I+(1,l,-,ccw)``, ``C_T+(3,l,L)``, ``R_II-(4,7)`` or ``C_I-``."""
    m = _MOVE_RE.match(_bounded_text(text, "move"))
    if not m:
        raise NotationError(
            f"not a move: {clip(text)!r} "
            "(expected e.g. R_I+(1,l,-,ccw), C_T+(3,l,L), R_I-(2), C_I-)"
        )
    kind, body = m.group(1), m.group(3)
    text = clip(text)
    args = [a.strip() for a in body.split(",")] if body and body.strip() else []
    usage = f"{kind}({_ARITY[kind].replace(' ', ',')})"
    if kind in ("C_I-", "C_T-"):
        if args:
            raise NotationError(f"{text.strip()}: {kind} takes no parameters")
        return Move(kind)
    if kind in ("R_I+", "C_I+", "C_T+"):
        if len(args) not in (3, 4):
            raise NotationError(f"{text.strip()}: expected {usage}")
        k = _seg(args[0], text.strip())
        d = _pick(args[1], ("l", "r"), "d", text.strip())
        mark_vals = ("+", "-") if kind == "R_I+" else ("U", "L")
        mark = _pick(args[2], mark_vals, "s" if kind == "R_I+" else "v", text.strip())
        t = _pick(args[3], ("cw", "ccw"), "t", text.strip()) if len(args) == 4 else None
        return Move(kind, (k,), (d,), mark, t)
    if kind == "R_II+":
        if len(args) not in (5, 6):
            raise NotationError(f"{text.strip()}: expected {usage}")
        a, b = _seg(args[0], text.strip()), _seg(args[2], text.strip())
        da = _pick(args[1], ("l", "r"), "da", text.strip())
        db = _pick(args[3], ("l", "r"), "db", text.strip())
        v = _pick(args[4], ("U", "L"), "v", text.strip())
        t = _pick(args[5], ("cw", "ccw"), "t", text.strip()) if len(args) == 6 else None
        return Move(kind, (a, b), (da, db), v, t)
    want = {"R_I-": 1, "R_II-": 2, "R_III": 3}[kind]
    if len(args) != want:
        raise NotationError(f"{text.strip()}: expected {usage}")
    segs = tuple(_seg(a, text.strip()) for a in args)
    return Move(kind, tuple(sorted(segs)) if kind != "R_I-" else segs)


def parse_moves(texts: list[str]) -> list[Move]:
    """Parse several moves; each text may also hold several moves separated by spaces/arrows."""
    out = []
    for t in texts:
        _bounded_text(t, "move")
        for part in re.split(r"\s*(?:->|→|;)\s*|\s+(?![^(]*\))", t.strip()):
            if part:
                out.append(parse_move(part))
    return out


# -- P-data ----------------------------------------------------------------------------------------
VALUE = {("-", "U"): 1, ("-", "L"): 2, ("+", "U"): 3, ("+", "L"): 4}


def pdata_rows(d: Diagram) -> list[list]:
    """The 5-row P-data: passage index, crossing number, sign, U/L, value code."""
    signs = ["+" if s > 0 else "-" for s in d.signs]
    row3 = [signs[c] for c in d.word]
    row4 = ["U" if o else "L" for o in d.over]
    return [
        list(range(1, len(d.word) + 1)),
        [c + 1 for c in d.word],
        row3,
        row4,
        [VALUE[(s, u)] for s, u in zip(row3, row4, strict=True)],
    ]


def pdata_text(d: Diagram) -> str:
    """P-data as one line of ``;``-separated rows (the form ``--pdata`` accepts)."""
    rows = pdata_rows(d)
    if not rows[0]:
        return ""
    return "; ".join(" ".join(str(x) for x in row) for row in rows)


def _pdata_parse(text: str) -> tuple[list[int], list[bool], dict[int, int]]:
    """Rows of P-data -> (word labels, over, eps by label)."""
    body = _bounded_text(text, "P-data").strip()
    if body in ("", "[]", "()", "-", "empty"):
        return [], [], {}
    rows = _pdata_rows(body)
    labels = _pdata_columns(rows)
    cols = _pdata_crossings(rows, labels)
    over = [x == "U" for x in rows[3]]
    eps = {}
    for lab, (a, _b) in cols.items():
        sign = 1 if rows[2][a] == "+" else -1
        eps[lab] = sign if over[a] else -sign
    return labels, over, eps


def _pdata_rows(body: str) -> list[list[str]]:
    """The five rows of P-data text, checked for shape: equal lengths, an even count, and a
    first row counting the passages."""
    rows = [r.split() for r in re.split(r"[;\n/]", body.replace(",", " ")) if r.strip()]
    if len(rows) != 5:
        raise NotationError(
            f"P-data needs 5 rows (index, crossing, sign, U/L, value), got {len(rows)}"
        )
    if len({len(r) for r in rows}) != 1:
        raise NotationError(f"P-data rows differ in length: {[len(r) for r in rows]}")
    m = len(rows[0])
    if m > 2 * MAX_STATE_CROSSINGS:
        raise NotationError(f"P-data has {m // 2} crossings, more than {MAX_STATE_CROSSINGS}")
    if m % 2:
        raise NotationError(
            f"P-data has {m} columns; every crossing is passed twice, so it must be even"
        )
    for i, x in enumerate(rows[0]):
        if x != str(i + 1):
            raise NotationError(
                f"P-data row 1 must count passages 1..{m}; column {i + 1} is {clip(x)!r}"
            )
    return rows


def _pdata_columns(rows: list[list[str]]) -> list[int]:
    """Every column's entries checked one by one (a positive crossing number, a sign, U or L, the
    value that sign and U/L give); returns the crossing numbers."""
    labels = [
        bounded_int(x, f"P-data row 2, column {i + 1}: crossing number")
        for i, x in enumerate(rows[1])
    ]
    for i, x in enumerate(rows[2]):
        if x not in ("+", "-"):
            raise NotationError(
                f"P-data row 3, column {i + 1}: sign must be + or -, got {clip(x)!r}"
            )
    for i, x in enumerate(rows[3]):
        if x not in ("U", "L"):
            raise NotationError(f"P-data row 4, column {i + 1}: must be U or L, got {clip(x)!r}")
    for i, x in enumerate(rows[4]):
        want = VALUE[(rows[2][i], rows[3][i])]
        if x != str(want):
            raise NotationError(
                f"P-data row 5, column {i + 1}: value {clip(x)!r} contradicts "
                f"{rows[2][i]}/{rows[3][i]} (which is {want})"
            )
    return labels


def _pdata_crossings(rows: list[list[str]], labels: list[int]) -> dict[int, list[int]]:
    """The two columns of each crossing, checked: passed exactly twice, with one sign, once U
    and once L."""
    cols: dict[int, list[int]] = {}
    for i, lab in enumerate(labels):
        cols.setdefault(lab, []).append(i)
    for lab, qs in cols.items():
        if len(qs) != 2:
            raise NotationError(f"P-data: crossing {lab} is passed {len(qs)} time(s), not twice")
        a, b = qs
        if rows[2][a] != rows[2][b]:
            raise NotationError(
                f"P-data: crossing {lab} has sign {rows[2][a]} in column {a + 1} "
                f"but {rows[2][b]} in column {b + 1}"
            )
        if rows[3][a] == rows[3][b]:
            raise NotationError(
                f"P-data: crossing {lab} is {rows[3][a]} in both columns {a + 1} and {b + 1}"
            )
    return cols


# -- Face List -------------------------------------------------------------------------------------
_FACE_RE = re.compile(rf"F\s*({NUMBER})\s*\(([^()]*)\)", re.ASCII)
_ENTRY_RE = re.compile(rf"^({NUMBER})([fb]?)$", re.ASCII)


def parse_face_list(text: str) -> list[tuple[tuple[int, int], ...]]:
    """Parse ``F1(2b,4f) F2(2f,5,3f) F3(1,3b,4b)`` into entry tuples (outer face last)."""
    body = _bounded_text(text, "Face List").strip()
    faces = []
    pos = 0
    for m in _FACE_RE.finditer(body):
        if body[pos : m.start()].strip():
            raise NotationError(f"Face List: cannot read {clip(body[pos : m.start()].strip())!r}")
        pos = m.end()
        if int(m.group(1)) != len(faces) + 1:
            raise NotationError(
                f"Face List: face F{m.group(1)} is out of order (expected F{len(faces) + 1})"
            )
        entries = []
        for raw in m.group(2).split(","):
            e = _ENTRY_RE.match(raw.strip())
            if not e:
                raise NotationError(
                    f"Face List: entry {clip(raw.strip())!r} in F{m.group(1)} "
                    "is not like 3, 2f or 4b"
                )
            kind = {"": 0, "b": 1, "f": 2}[e.group(2)]
            entries.append((int(e.group(1)), kind))
        faces.append(tuple(entries))
    if body[pos:].strip():
        raise NotationError(f"Face List: cannot read {clip(body[pos:].strip())!r}")
    if not faces:
        raise NotationError("Face List is empty (a straight string is F1(1))")
    return faces


def _normal(entries: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
    i = entries.index(min(entries))
    return entries[i:] + entries[:i]


def from_pdata(pdata: str, faces: str | None = None, surface: str = "plane") -> Diagram:
    """Build a state from P-data text and, in the plane, its Face List (which marks the outer face).

    On the sphere the Face List is optional; when given it is still checked.
    """
    labels, over, eps = _pdata_parse(pdata)
    sphere = Diagram.from_passages(labels, over, eps, None)
    if faces is None:
        if surface == "plane" and sphere.n > 0:
            raise NotationError(
                "in the plane P-data alone does not fix the outer face (the paper's A vs C): "
                "give the Face List too, or use the sphere"
            )
        return sphere if surface == "sphere" else Diagram(sphere.word, sphere.over, sphere.eps, 0)
    given = parse_face_list(faces)
    actual = {f.entries: f for f in sphere.faces}
    if len(given) != len(actual):
        raise DiagramError(
            f"Face List has {len(given)} faces but this P-data has {len(actual)} "
            f"(n+1 = {sphere.n + 1})"
        )
    for i, entries in enumerate(given):
        if _normal(entries) not in actual:
            text = ",".join(
                str(s) if k == 0 else f"{s}{'b' if k == 1 else 'f'}" for s, k in entries
            )
            raise DiagramError(
                f"Face List does not match the P-data: F{i + 1}({text}) is not a face"
            )
    if len({_normal(e) for e in given}) != len(given):
        raise DiagramError("Face List names the same face twice")
    if surface == "sphere":
        return sphere
    outer = actual[_normal(given[-1])]
    return Diagram(sphere.word, sphere.over, sphere.eps, min(outer.darts))


# -- state codes -----------------------------------------------------------------------------------
_CODE_RE = re.compile(rf"^([ps])([ou]):((?:{NUMBER}[UL])*):([+-]*)(?::({NUMBER}[fb]?))?$", re.ASCII)


def _outer_entry(d: Diagram) -> str:
    return d.faces[-1].text().split(",")[0]


def format_code(d: Diagram, ends: str = "oriented") -> str:
    """The code of ``d`` as given (no canonicalisation): ``po:1U2L3U1L2U3L:---:1``.

    Fields: surface ``p``/``s`` and ends ``o``/``u``; passages (crossing number and U/L);
    one crossing sign per crossing; in the plane the smallest entry of the outer face.
    """
    passages = "".join(f"{c + 1}{'U' if o else 'L'}" for c, o in zip(d.word, d.over, strict=True))
    signs = "".join("+" if s > 0 else "-" for s in d.signs)
    head = f"{'s' if d.outer is None else 'p'}{'u' if ends == 'unoriented' else 'o'}"
    code = f"{head}:{passages}:{signs}"
    return code if d.outer is None else f"{code}:{_outer_entry(d)}"


def parse_code(code: str) -> tuple[Diagram, str]:
    """Parse a state code back into (diagram, ends)."""
    m = _CODE_RE.match(_bounded_text(code, "state code").strip())
    if not m:
        raise NotationError(
            f"not a state code: {clip(code)!r} (expected e.g. po:1U2L3U1L2U3L:---:1)"
        )
    surf, ends, passages, signs, outer = m.groups()
    code = clip(code)
    if (surf == "p") != (outer is not None):
        raise NotationError(
            f"state code {code!r}: a plane code ends with its outer face, a sphere code does not"
        )
    toks = re.findall(r"([0-9]+)([UL])", passages)
    if len(toks) > 2 * MAX_STATE_CROSSINGS:
        raise NotationError(
            f"state code has {len(toks) // 2} crossings, more than {MAX_STATE_CROSSINGS}"
        )
    labels = [int(n) for n, _ in toks]
    over = [u == "U" for _, u in toks]
    n = len(set(labels))
    if len(signs) != n:
        raise NotationError(f"state code {code!r}: {len(signs)} signs for {n} crossings")
    if sorted(set(labels)) != list(range(1, n + 1)):
        raise NotationError(f"state code {code!r}: crossings must be numbered 1..{n}")
    first: dict[int, int] = {}
    for q, lab in enumerate(labels):
        first.setdefault(lab, q)
    eps = {}
    for lab in range(1, n + 1):
        if lab not in first:
            continue
        s = 1 if signs[lab - 1] == "+" else -1
        eps[lab] = s if over[first[lab]] else -s
    sphere = Diagram.from_passages(labels, over, eps, None)
    if sphere.word != tuple(x - 1 for x in labels):
        raise NotationError(f"state code {code!r}: crossings must be numbered by first passage")
    if outer is None:
        return sphere, "unoriented" if ends == "u" else "oriented"
    e = _ENTRY_RE.match(outer)
    seg = int(e.group(1))
    if not 1 <= seg <= sphere.nsegments:
        raise NotationError(f"state code {code!r}: outer face segment {seg} does not exist")
    d = Diagram.from_passages(sphere.word, sphere.over, sphere.eps, dart(seg, e.group(2) != "b"))
    if format_code(d).split(":")[-1] != outer:
        raise NotationError(f"state code {code!r}: {outer} is not the first entry of a face")
    return d, "unoriented" if ends == "u" else "oriented"
