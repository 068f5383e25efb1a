"""Knot invariants of the closure of an open string diagram, and knot identification.

A diagram is ``(word, over, sign)``: ``word[p]`` is the crossing met at passage ``p`` (crossings
numbered by first passage), ``over[p]`` whether that passage is the over strand, ``sign[c]`` the
right-hand-rule sign of crossing ``c``. The closure's oriented Gauss code is ``word`` read
cyclically. Everything here depends only on the sphere diagram (Gauss code + over + sign).

Conventions (checked in tests/test_invariants.py, explained in docs/invariants.md):
Kauffman bracket <O> = 1, <X> = A<)(> + A^-1<=> with the A-smoothing joining the two regions
swept by turning the over strand counter-clockwise; V(t) = (-A^3)^-w <D> at A = t^(-1/4). This
satisfies t^-1 V(L+) - t V(L-) = (t^1/2 - t^-1/2) V(L0), so the all-positive trefoil has
V = t + t^3 - t^4 = KnotInfo's ``3_1``; the left-handed trefoil is ``m3_1``.
"""

from __future__ import annotations

import functools
import random
from collections.abc import Sequence

import numpy as np

from knotplan.core.diagram import relabel_by_first_passage
from knotplan.knots.knottable import (
    KnotNameError,
    KnotType,
    Laurent,
    Terms,
    knot_table,
    knotinfo_record,
    parse_knot_name,
    symmetrize_alexander,
)

__all__ = [
    "KnotNameError",
    "KnotType",
    "GaussCode",
    "Laurent",
    "alexander_polynomial",
    "braid_to_diagram",
    "canonical_key",
    "determinant",
    "is_planar",
    "jones_polynomial",
    "jones_polynomial_reference",
    "kauffman_bracket",
    "kauffman_bracket_reference",
    "knot_candidates",
    "knot_type",
    "knotinfo_diagram",
    "mirror_diagram",
    "parse_knot_name",
    "pd_to_diagram",
    "random_planar_diagram",
    "reduce_kinks",
    "writhe",
]

#: A closed knot diagram as signed Gauss code: the crossing labels along the strand, whether
#: each passage is the over one, and each crossing's sign (not a
#: :class:`knotplan.core.diagram.Diagram`, which is an open string state with its faces).
GaussCode = tuple[tuple[int, ...], tuple[bool, ...], tuple[int, ...]]
Legs = tuple[tuple[int, int, int, int], ...]


# ---------------------------------------------------------------------------------------------
# Gauss code plumbing
# ---------------------------------------------------------------------------------------------


def _as_diagram(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> GaussCode:
    """Validate and freeze a diagram: every crossing passed twice, once over, sign ±1."""
    w, o, s = tuple(int(c) for c in word), tuple(bool(b) for b in over), tuple(int(x) for x in sign)
    n = len(s)
    if len(w) != 2 * n or len(o) != 2 * n:
        raise ValueError(f"diagram with {n} signs needs word and over of length {2 * n}")
    seen_over = [0] * n
    count = [0] * n
    for c, b in zip(w, o, strict=True):
        if not 0 <= c < n:
            raise ValueError(f"crossing index {c} out of range 0..{n - 1}")
        count[c] += 1
        seen_over[c] += b
    if any(k != 2 for k in count) or any(k != 1 for k in seen_over):
        raise ValueError("each crossing must be passed exactly twice, once over and once under")
    if any(x not in (1, -1) for x in s):
        raise ValueError("crossing signs must be +1 or -1")
    return w, o, s


def _relabel(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> GaussCode:
    """Renumber crossings by first passage (signs follow their crossings)."""
    new_word, new_sign = relabel_by_first_passage(word, sign)
    return new_word, tuple(over), new_sign


def writhe(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> int:
    """Writhe = sum of crossing signs."""
    return int(sum(sign))


def mirror_diagram(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> GaussCode:
    """Mirror image through the table plane: every crossing switched, every sign negated."""
    return tuple(word), tuple(not b for b in over), tuple(-x for x in sign)


def reduce_kinks(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> GaussCode:
    """Remove Reidemeister-I kinks (crossings whose passages are cyclically adjacent), repeatedly.

    The closure's knot type is unchanged; only the writhe changes. Result is relabelled.
    """
    w, o = list(word), list(over)
    changed = True
    while changed and w:
        changed = False
        m = len(w)
        for p in range(m):
            q = (p + 1) % m
            if w[p] == w[q]:
                keep = [i for i in range(m) if i not in (p, q)]
                w = [w[i] for i in keep]
                o = [o[i] for i in keep]
                changed = True
                break
    return _relabel(w, o, sign)


def canonical_key(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> tuple:
    """Key of the closed oriented-or-reversed sphere diagram, invariant under rotating the word.

    Minimum over start passages (over passages only, an invariant choice) and both directions of
    the relabelled code; reversal keeps crossing signs.
    """
    m = len(word)
    if m == 0:
        return ()
    best: list[int] | None = None
    for w, o in ((word, over), (word[::-1], over[::-1])):
        ww, oo = list(w) * 2, list(o) * 2
        for start in range(m):
            if not oo[start]:
                continue
            label: dict[int, int] = {}
            code: list[int] = []
            tie = best is not None  # still equal to best so far: compare as we go
            for i in range(start, start + m):
                c = ww[i]
                k = label.get(c)
                if k is None:
                    k = label[c] = len(label)
                x = 2 * k + oo[i]
                if tie:
                    y = best[len(code)]  # type: ignore[index]
                    if x > y:
                        break
                    tie = x == y
                code.append(x)
            else:
                sgn = [0] * len(label)
                for c, k in label.items():
                    sgn[k] = sign[c]
                code.extend(sgn)
                if best is None or code < best:
                    best = code
    return tuple(best)  # type: ignore[arg-type]


def _legs(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> Legs:
    """Per crossing, its four edge ends in counter-clockwise order starting at incoming under.

    Edge p runs from passage p to p+1; end 2p is its tail, 2p+1 its head. A positive crossing
    reads (u_in, o_out, u_out, o_in) counter-clockwise, a negative one (u_in, o_in, u_out, o_out).
    """
    m = len(word)
    n = m // 2
    u_in = [0] * n
    u_out = [0] * n
    o_in = [0] * n
    o_out = [0] * n
    for p, c in enumerate(word):
        e_in, e_out = 2 * ((p - 1) % m) + 1, 2 * p
        if over[p]:
            o_in[c], o_out[c] = e_in, e_out
        else:
            u_in[c], u_out[c] = e_in, e_out
    return tuple(
        (u_in[c], o_out[c], u_out[c], o_in[c])
        if sign[c] > 0
        else (u_in[c], o_in[c], u_out[c], o_out[c])
        for c in range(n)
    )


def _count_cycles(perm: list[int]) -> int:
    """Number of cycles of a permutation given as a list."""
    seen = [False] * len(perm)
    cycles = 0
    for i in range(len(perm)):
        if not seen[i]:
            cycles += 1
            j = i
            while not seen[j]:
                seen[j] = True
                j = perm[j]
    return cycles


def is_planar(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> bool:
    """Whether (Gauss code, over, sign) is realisable on the sphere: the map has n + 2 faces."""
    w, o, s = _as_diagram(word, over, sign)
    n = len(s)
    if n == 0:
        return True
    rot = [0] * (4 * n)
    for legs in _legs(w, o, s):
        for i in range(4):
            rot[legs[i]] = legs[(i + 1) % 4]
    faces = _count_cycles([rot[x ^ 1] for x in range(4 * n)])
    return faces == n + 2


def random_planar_diagram(rng: random.Random, n: int, kink_free: bool = False) -> GaussCode:
    """Random sphere-realisable closed n-crossing diagram by rejection sampling (for tests and
    benchmarks): random Gauss code, over/under and signs, kept only if planar."""
    while True:
        word = [c for c in range(n) for _ in (0, 1)]
        rng.shuffle(word)
        if kink_free and any(word[i] == word[(i + 1) % (2 * n)] for i in range(2 * n)):
            continue
        first_over: dict[int, bool] = {}
        over = []
        for c in word:
            over.append(not first_over[c] if c in first_over else rng.random() < 0.5)
            first_over.setdefault(c, over[-1])
        diagram = _relabel(word, over, [rng.choice((1, -1)) for _ in range(n)])
        if is_planar(*diagram):
            return diagram


# ---------------------------------------------------------------------------------------------
# Kauffman bracket and Jones polynomial
# ---------------------------------------------------------------------------------------------


def _poly_mul(a: dict[int, int], b: dict[int, int]) -> dict[int, int]:
    out: dict[int, int] = {}
    for ea, ca in a.items():
        for eb, cb in b.items():
            out[ea + eb] = out.get(ea + eb, 0) + ca * cb
    return out


def _bracket_reference_legs(legs: Legs, fixed: tuple[tuple[int, int], ...], m: int) -> dict:
    """Plain 2^n state sum: <D> as {A-exponent: coeff}; ``fixed`` are pre-joined end pairs."""
    n = len(legs)
    d = {2: -1, -2: -1}
    out: dict[int, int] = {}
    for state in range(1 << n):
        join = list(range(m))
        for a, b in fixed:
            join[a], join[b] = b, a
        a_count = 0
        for c, (l0, l1, l2, l3) in enumerate(legs):
            if state >> c & 1:
                pairs = ((l0, l3), (l1, l2))
            else:
                pairs = ((l0, l1), (l2, l3))
                a_count += 1
            for x, y in pairs:
                join[x], join[y] = y, x
        loops = _count_cycles([join[x ^ 1] for x in range(m)]) // 2
        term = {2 * a_count - n: 1}
        for _ in range(loops - 1):
            term = _poly_mul(term, d)
        for e, c in term.items():
            out[e] = out.get(e, 0) + c
    return {e: c for e, c in out.items() if c}


@functools.lru_cache(maxsize=64)
def _state_tables(n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Per (crossings, ends): state bits, B-counts, the (B-count*width + loops) -> A-poly matrix,
    its A-exponents and width."""
    states = np.arange(1 << n, dtype=np.int64)
    bits = ((states[:, None] >> np.arange(n)) & 1).astype(np.int64)
    pop = bits.sum(axis=1)
    max_loops = m // 2 + 1
    # A-exponents run over [-(n + 2*max_loops), n + 2*max_loops]; index = exponent + off.
    off = n + 2 * max_loops
    tensor = np.zeros((n + 1, max_loops + 1, 2 * off + 1), dtype=np.int64)
    dpow = {0: 1}
    for loops in range(1, max_loops + 1):
        for k in range(n + 1):
            for e, c in dpow.items():
                tensor[k, loops, n - 2 * k + e + off] += c
        dpow = _poly_mul(dpow, {2: -1, -2: -1})
    return bits, pop, tensor.reshape(-1, 2 * off + 1), np.arange(-off, off + 1), max_loops + 1


_CHUNK_BITS = 14


def _bracket_fast_legs(legs: Legs, fixed: tuple[tuple[int, int], ...], m: int) -> dict:
    """Vectorised 2^n state sum (numpy): loops counted by pointer doubling on all states at once."""
    n = len(legs)
    if n == 0:
        return _bracket_reference_legs(legs, fixed, m)
    mu_a = np.arange(m, dtype=np.int64)
    mu_b = mu_a.copy()
    cross = np.zeros(m, dtype=np.int64)
    for a, b in fixed:
        mu_a[a], mu_a[b], mu_b[a], mu_b[b] = b, a, b, a
    for c, (l0, l1, l2, l3) in enumerate(legs):
        mu_a[l0], mu_a[l1], mu_a[l2], mu_a[l3] = l1, l0, l3, l2
        mu_b[l0], mu_b[l3], mu_b[l1], mu_b[l2] = l3, l0, l2, l1
        cross[[l0, l1, l2, l3]] = c
    tau = np.arange(m) ^ 1
    # sigma = mu o tau on ends: follow an edge to its other end, then the smoothing's join.
    sig_a, sig_b, cross_t = mu_a[tau], mu_b[tau], cross[tau]
    bits_all, pop_all, tensor, exps, width = _state_tables(n, m)
    steps = max(1, int(np.ceil(np.log2(m))))
    total = np.zeros(tensor.shape[1], dtype=np.int64)
    chunk = 1 << min(n, _CHUNK_BITS)
    for s0 in range(0, 1 << n, chunk):
        bits, pop = bits_all[s0 : s0 + chunk], pop_all[s0 : s0 + chunk]
        size = bits.shape[0]
        base = (np.arange(size, dtype=np.int64) * m)[:, None]
        perm = (np.where(bits[:, cross_t] == 1, sig_b, sig_a) + base).ravel()
        lab = np.arange(size * m, dtype=np.int64)
        ident = lab.copy()
        for _ in range(steps):
            lab = np.minimum(lab, lab[perm])
            perm = perm[perm]
        loops = np.count_nonzero((lab == ident).reshape(size, m), axis=1) >> 1
        hist = np.bincount(pop * width + loops, minlength=tensor.shape[0])
        total += hist @ tensor
    nz = np.nonzero(total)[0]
    return {int(exps[i]): int(total[i]) for i in nz}


def _jones_from_bracket(bracket: dict[int, int], w: int) -> Laurent:
    """V(t) = (-A^3)^-w <D> with A = t^(-1/4); exponents kept in quarters then reduced."""
    sgn = -1 if w % 2 else 1
    return Laurent.from_dict({-(e - 3 * w): sgn * c for e, c in bracket.items()}, "t", 4)


def kauffman_bracket_reference(
    word: Sequence[int], over: Sequence[bool], sign: Sequence[int]
) -> Laurent:
    """Kauffman bracket <D> in A by the plain state sum (slow reference; no kink removal)."""
    w, o, s = _as_diagram(word, over, sign)
    return Laurent.from_dict(_bracket_reference_legs(_legs(w, o, s), (), 2 * len(w)), "A")


def jones_polynomial_reference(
    word: Sequence[int], over: Sequence[bool], sign: Sequence[int]
) -> Laurent:
    """Jones polynomial from the plain state sum (slow reference, for cross-checks)."""
    w, o, s = _as_diagram(word, over, sign)
    return _jones_from_bracket(_bracket_reference_legs(_legs(w, o, s), (), 2 * len(w)), sum(s))


def kauffman_bracket(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> Laurent:
    """Kauffman bracket <D> in A (fast vectorised state sum; diagram as given, kinks included)."""
    w, o, s = _as_diagram(word, over, sign)
    return Laurent.from_dict(_bracket_fast_legs(_legs(w, o, s), (), 2 * len(w)), "A")


@functools.lru_cache(maxsize=1 << 20)
def _jones_terms_canonical(key: tuple) -> Terms:
    """Jones terms of a reduced diagram given by its canonical key (cached)."""
    m = (len(key) * 2) // 3
    code, sgn = key[:m], key[m:]
    word = tuple(x >> 1 for x in code)
    over = tuple(bool(x & 1) for x in code)
    jones = _jones_from_bracket(_bracket_fast_legs(_legs(word, over, sgn), (), 2 * m), sum(sgn))
    if jones.scale != 1:
        raise AssertionError("knot Jones polynomial with fractional exponents")
    return jones.terms


@functools.lru_cache(maxsize=1 << 20)
def _reduced_key(word: tuple, over: tuple, sign: tuple) -> tuple:
    """Canonical key of the kink-reduced diagram (cached on the raw input)."""
    return canonical_key(*reduce_kinks(*_as_diagram(word, over, sign)))


def _key(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> tuple:
    return _reduced_key(tuple(word), tuple(over), tuple(sign))


def jones_polynomial(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> Laurent:
    """Jones polynomial V(t) of the closure (integer powers): kinks removed, cached by key."""
    return Laurent(_jones_terms_canonical(_key(word, over, sign)))


# ---------------------------------------------------------------------------------------------
# Alexander polynomial
# ---------------------------------------------------------------------------------------------


def _pmul(a: list[int], b: list[int]) -> list[int]:
    if not a or not b:
        return []
    out = [0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x:
            for j, y in enumerate(b):
                out[i + j] += x * y
    return out


def _psub(a: list[int], b: list[int]) -> list[int]:
    out = [0] * max(len(a), len(b))
    for i, x in enumerate(a):
        out[i] += x
    for i, y in enumerate(b):
        out[i] -= y
    while out and out[-1] == 0:
        out.pop()
    return out


def _pdiv_exact(a: list[int], b: list[int]) -> list[int]:
    """Exact quotient a / b in Z[t] (b divides a; guaranteed by Bareiss)."""
    a = list(a)
    if not a:
        return []
    q = [0] * (len(a) - len(b) + 1)
    for i in range(len(q) - 1, -1, -1):
        coef, rem = divmod(a[i + len(b) - 1], b[-1])
        if rem:
            raise ArithmeticError("inexact polynomial division")
        q[i] = coef
        if coef:
            for j, y in enumerate(b):
                a[i + j] -= coef * y
    if any(a):
        raise ArithmeticError("inexact polynomial division")
    while q and q[-1] == 0:
        q.pop()
    return q


def _det_bareiss(mat: list[list[list[int]]]) -> list[int]:
    """Determinant over Z[t] by fraction-free (Bareiss) elimination; sign not tracked."""
    size = len(mat)
    if size == 0:
        return [1]
    a = [row[:] for row in mat]
    prev = [1]
    for k in range(size - 1):
        if not a[k][k]:
            swap = next((r for r in range(k + 1, size) if a[r][k]), None)
            if swap is None:
                return []
            a[k], a[swap] = a[swap], a[k]
        for i in range(k + 1, size):
            for j in range(k + 1, size):
                a[i][j] = _pdiv_exact(_psub(_pmul(a[i][j], a[k][k]), _pmul(a[i][k], a[k][j])), prev)
        prev = a[k][k]
    return a[size - 1][size - 1]


@functools.lru_cache(maxsize=1 << 18)
def _alexander_terms_canonical(key: tuple) -> Terms:
    """Normalised Alexander terms from the Fox matrix of the Wirtinger presentation (cached)."""
    m = (len(key) * 2) // 3
    n = m // 2
    if n == 0:
        return ((0, 1),)
    code, sgn = key[:m], key[m:]
    word = [x >> 1 for x in code]
    over = [x & 1 for x in code]
    arc = [0] * m  # arc of edge p (p -> p+1): a new arc starts after every under passage
    under_seen = 0
    for p in range(m):
        under_seen += not over[p]
        arc[p] = under_seen % n
    mat = [[[] for _ in range(n)] for _ in range(n)]
    for p in range(m):
        if not over[p]:
            continue
        c = word[p]
        q = next(r for r in range(m) if word[r] == c and r != p)
        k, i, j = arc[p], arc[(q - 1) % m], arc[q]
        # Fox derivatives of x_k x_i x_k^-1 x_j^-1 (positive) or x_k^-1 x_i x_k x_j^-1 times t.
        entries = (
            ((k, [1, -1]), (i, [0, 1]), (j, [-1]))
            if sgn[c] > 0
            else ((k, [-1, 1]), (i, [1]), (j, [0, -1]))
        )
        for col, poly in entries:
            mat[c][col] = _psub(mat[c][col], [-x for x in poly])  # += poly
    det = _det_bareiss([row[:-1] for row in mat[:-1]])
    if not det:
        raise AssertionError("zero Alexander polynomial for a knot diagram")
    return symmetrize_alexander(tuple((e, c) for e, c in enumerate(det) if c))


def alexander_polynomial(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> Laurent:
    """Alexander polynomial of the closure: symmetric (Δ(t) = Δ(1/t)), positive leading coeff.

    KnotInfo prints the same polynomial multiplied by t^g (``1-t+ t^2`` for the trefoil).
    """
    return Laurent(_alexander_terms_canonical(_key(word, over, sign)))


def determinant(word: Sequence[int], over: Sequence[bool], sign: Sequence[int]) -> int:
    """Knot determinant |Δ(-1)| (= |V(-1)|)."""
    return abs(int(alexander_polynomial(word, over, sign)(-1)))


# ---------------------------------------------------------------------------------------------
# Converters and identification
# ---------------------------------------------------------------------------------------------


def pd_to_diagram(pd: Sequence[Sequence[int]] | str) -> GaussCode:
    """Convert a knot PD code (KnotInfo/KnotAtlas: X[a,b,c,d], a = incoming under strand,
    counter-clockwise, edges labelled consecutively along the orientation) to (word, over, sign).
    """
    if isinstance(pd, str):
        import json

        pd = json.loads(pd) if pd.strip() else []
    crossings = [tuple(int(x) for x in x4) for x4 in pd]
    n = len(crossings)
    if n == 0:
        return (), (), ()
    labels = sorted({x for c in crossings for x in c})
    m = len(labels)
    if m != 2 * n:
        raise ValueError("PD code of a knot must use 2n distinct edge labels")
    succ = {labels[i]: labels[(i + 1) % m] for i in range(m)}
    enter: dict[int, tuple[int, bool]] = {}  # edge -> (crossing it runs into, as over strand?)
    signs = []
    for idx, (a, b, c, d) in enumerate(crossings):
        if succ[a] != c:
            raise ValueError(f"PD crossing {[a, b, c, d]}: under strand must run {a}->{succ[a]}")
        if succ[d] == b:  # over strand runs d -> b: positive crossing
            signs.append(1)
            enter[d] = (idx, True)
        elif succ[b] == d:
            signs.append(-1)
            enter[b] = (idx, True)
        else:
            raise ValueError(f"PD crossing {[a, b, c, d]}: over strand edges not consecutive")
        enter[a] = (idx, False)
    word, over = [], []
    for e in labels:
        x, is_over = enter[e]
        word.append(x)
        over.append(is_over)
    return _relabel(word, over, signs)


def braid_to_diagram(braid: Sequence[int] | str) -> GaussCode:
    """Closure of a braid word (KnotInfo style: ``[1,-2,1]``, σ_i positive) as a knot diagram.

    Positive σ_i: the strand moving from position i to i+1 passes over (a positive crossing).
    Raises ValueError when the closure has more than one component.
    """
    if isinstance(braid, str):
        import json

        braid = json.loads(braid) if braid.strip() else []
    gens = [int(g) for g in braid]
    strands = max((abs(g) for g in gens), default=0) + 1
    word: list[int] = []
    over: list[bool] = []
    pos, visited = 0, set()
    while pos not in visited:
        visited.add(pos)
        for level, g in enumerate(gens):
            i = abs(g) - 1
            if pos == i:
                word.append(level)
                over.append(g > 0)
                pos = i + 1
            elif pos == i + 1:
                word.append(level)
                over.append(g < 0)
                pos = i
    if len(visited) != strands:
        raise ValueError(f"braid {gens} closes to a link, not a knot")
    return _relabel(word, over, [1 if g > 0 else -1 for g in gens])


def knotinfo_diagram(name: str) -> GaussCode:
    """(word, over, sign) of a KnotInfo prime knot from its PD code; ``m`` prefix mirrors it."""
    base = name.removeprefix("m")
    diagram = pd_to_diagram(knotinfo_record(base).pd)
    return mirror_diagram(*diagram) if name.startswith("m") else diagram


def knot_candidates(
    word: Sequence[int], over: Sequence[bool], sign: Sequence[int], max_crossings: int = 7
) -> tuple[KnotType, ...]:
    """All table knots (≤ max_crossings, composites included) whose Jones and Alexander match."""
    key = _key(word, over, sign)
    if not key:
        return (parse_knot_name("0_1"),)
    table = knot_table(max_crossings)
    idxs = table.by_jones.get(_jones_terms_canonical(key), ())
    if len(idxs) == 1 and len(key) // 3 <= max_crossings:
        # Any knot with an n-crossing diagram has crossing number <= n, so the table is complete
        # for it and Jones alone is decisive when it is unique in the table.
        return (table.entries[idxs[0]][0],)
    if not idxs:
        return ()
    alex = _alexander_terms_canonical(key)
    return tuple(table.entries[i][0] for i in idxs if table.entries[i][2] == alex)


def knot_type(
    word: Sequence[int], over: Sequence[bool], sign: Sequence[int], max_crossings: int = 7
) -> KnotType | None:
    """Identify the closure's knot type, or None if not in the table (or ambiguous).

    Exact for diagrams with at most ``max_crossings`` crossings after kink removal; for larger
    diagrams a hit means "same Jones and Alexander as that table knot".
    """
    cands = knot_candidates(word, over, sign, max_crossings)
    return cands[0] if len(cands) == 1 else None
