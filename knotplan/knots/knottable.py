"""KnotInfo-backed knot table: value types, knot names and the (Jones, Alexander) lookup.

Naming convention (see docs/invariants.md): a prime knot is named as in KnotInfo (``3_1``),
meaning the knot drawn by KnotInfo's ``pd_notation`` (whose Jones polynomial is KnotInfo's
``jones_polynomial`` field; for ``3_1`` that is the right-handed, all-positive trefoil). Its
mirror image gets an ``m`` prefix (``m3_1`` = left-handed trefoil). Amphichiral knots never
carry ``m``. Composites join prime factor names with ``#`` in a canonical order
(``3_1#3_1`` granny, ``3_1#m3_1`` square). Nothing is loaded at import time.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from knotplan.errors import KnotplanError

if TYPE_CHECKING:
    import sympy

Terms = tuple[tuple[int, int], ...]


class KnotNameError(KnotplanError, ValueError):
    """A knot name that cannot be parsed or is not in the KnotInfo table."""


@dataclass(frozen=True)
class Laurent:
    """Exact integer Laurent polynomial sum(c * var**(e/scale)); hashable, immutable.

    ``terms`` holds (e, c) pairs sorted by e with c != 0; ``scale`` > 1 only for fractional
    exponents (e.g. 2 for the half-integer Jones powers of even-component links).
    """

    terms: Terms
    var: str = "t"
    scale: int = 1

    @staticmethod
    def from_dict(coeffs: dict[int, int], var: str = "t", scale: int = 1) -> Laurent:
        """Build from {exponent*scale: coeff}, dropping zeros and reducing the scale."""
        items = [(e, c) for e, c in coeffs.items() if c]
        g = scale
        for e, _ in items:
            g = _gcd(g, e)
        g = max(g, 1)
        return Laurent(tuple(sorted((e // g, c) for e, c in items)), var, scale // g)

    @staticmethod
    def parse(text: str, var: str = "t") -> Laurent:
        """Parse KnotInfo-style text such as ``t^(-2)-t^(-1)+ 1-2*t+ t^2`` (integer powers)."""
        return Laurent(parse_terms(text, var), var)

    def __mul__(self, other: Laurent) -> Laurent:
        if self.var != other.var or self.scale != other.scale:
            raise ValueError("can only multiply Laurent polynomials in the same variable/scale")
        return Laurent(multiply_terms(self.terms, other.terms), self.var, self.scale)

    def mirror(self) -> Laurent:
        """Substitute var -> 1/var (the Jones polynomial of the mirror image)."""
        return Laurent(mirror_terms(self.terms), self.var, self.scale)

    def __call__(self, x: int) -> int | Fraction:
        """Evaluate at a nonzero integer (integer exponents only), exactly."""
        if self.scale != 1:
            raise ValueError("cannot evaluate a polynomial with fractional exponents at an int")
        total = sum((c * Fraction(x) ** e for e, c in self.terms), Fraction(0))
        return int(total) if total.denominator == 1 else total

    def to_sympy(self) -> sympy.Expr:
        """The polynomial as a sympy expression (presentation only; sympy imported on demand)."""
        import sympy

        v = sympy.Symbol(self.var)
        zero = sympy.Integer(0)
        return sum((c * v ** sympy.Rational(e, self.scale) for e, c in self.terms), zero)

    def __str__(self) -> str:
        if not self.terms:
            return "0"
        out = []
        for e, c in self.terms:
            if e == 0:
                mono = ""
            else:
                ex = str(e) if self.scale == 1 else f"{e}/{self.scale}"
                mono = (
                    self.var
                    if ex == "1"
                    else f"{self.var}^({ex})"
                    if "-" in ex or "/" in ex
                    else f"{self.var}^{ex}"
                )
            mag = abs(c)
            body = str(mag) if not mono else mono if mag == 1 else f"{mag}*{mono}"
            out.append(("-" if c < 0 else "+") + body)
        s = "".join(out)
        return s[1:] if s.startswith("+") else s


def _gcd(a: int, b: int) -> int:
    while b:
        a, b = b, a % b
    return abs(a)


_TERM = re.compile(r"([+-]?)\s*(\d*)\s*\*?\s*(?:(t)(?:\^\(?\s*([+-]?\d+)\s*\)?)?)?")


def parse_terms(text: str, var: str = "t") -> Terms:
    """Parse a KnotInfo polynomial string into sorted (exponent, coeff) terms."""
    s = text.replace(" ", "").replace(var, "t")
    coeffs: dict[int, int] = {}
    pos = 0
    while pos < len(s):
        m = _TERM.match(s, pos)
        if not m or m.end() == pos or not (m.group(2) or m.group(3)):
            raise ValueError(f"cannot parse polynomial {text!r} at {s[pos:]!r}")
        coef = int(m.group(2)) if m.group(2) else 1
        if m.group(1) == "-":
            coef = -coef
        exp = (int(m.group(4)) if m.group(4) else 1) if m.group(3) else 0
        coeffs[exp] = coeffs.get(exp, 0) + coef
        pos = m.end()
    return tuple(sorted((e, c) for e, c in coeffs.items() if c))


def multiply_terms(a: Terms, b: Terms) -> Terms:
    """Product of two term tuples."""
    out: dict[int, int] = {}
    for ea, ca in a:
        for eb, cb in b:
            out[ea + eb] = out.get(ea + eb, 0) + ca * cb
    return tuple(sorted((e, c) for e, c in out.items() if c))


def mirror_terms(a: Terms) -> Terms:
    """Terms of p(1/t)."""
    return tuple(sorted((-e, c) for e, c in a))


def symmetrize_alexander(a: Terms) -> Terms:
    """Normalise an Alexander polynomial (defined up to ±t^k): symmetric, positive leading term."""
    if not a:
        return a
    lo, hi = a[0][0], a[-1][0]
    if (lo + hi) % 2:
        raise ValueError("Alexander polynomial of a knot must have even span")
    mid = (lo + hi) // 2
    sgn = 1 if a[-1][1] > 0 else -1
    return tuple((e - mid, sgn * c) for e, c in a)


@dataclass(frozen=True)
class KnotType:
    """A knot type: canonical name, prime factors, chirality and crossing number."""

    name: str
    factors: tuple[str, ...]
    crossing_number: int
    is_amphichiral: bool
    mirror_name: str

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class _Prime:
    """One KnotInfo prime knot as stored (its own orientation/chirality)."""

    name: str
    crossing_number: int
    amphichiral: bool
    order: int
    pd: str
    braid: str
    jones: str
    alexander: str


_LOADED: dict[str, _Prime] = {}  # lazy cache: the KnotInfo rows read so far, in table order
_READ_UPTO = [-1]  # crossing number up to which _LOADED is complete


def _primes(upto: int = 99) -> dict[str, _Prime]:
    """KnotInfo knots with crossing number <= ``upto`` keyed by name, read lazily.

    KnotInfo's CSV (shipped in ``database_knotinfo``) is ordered by crossing number, so only
    the rows needed are parsed: the 7-crossing table reads 15 rows instead of ~3,000.
    """
    if upto <= _READ_UPTO[0]:
        return _LOADED
    import csv
    import os

    import database_knotinfo
    from database_knotinfo import Names

    path = os.path.join(
        database_knotinfo.__path__[0], Names.csv_path.value, Names.file_knot.value + ".csv"
    )
    _LOADED.clear()
    with open(path, newline="", encoding="utf-8") as fh:
        rows = csv.DictReader(fh, delimiter=Names.delimiter.value)
        for rec in rows:
            if not rec["crossing_number"].isdigit():
                continue  # the row of column descriptions
            cn = int(rec["crossing_number"])
            if cn > upto:
                break
            _LOADED[rec["name"]] = _Prime(
                name=rec["name"],
                crossing_number=cn,
                amphichiral="amphicheiral" in rec["symmetry_type"] or rec["name"] == "0_1",
                order=len(_LOADED),
                pd=rec["pd_notation"],
                braid=rec["braid_notation"],
                jones=rec["jones_polynomial"],
                alexander=rec["alexander_polynomial"],
            )
    _READ_UPTO[0] = upto
    return _LOADED


def _name_crossings(name: str) -> int:
    """Crossing number written in a KnotInfo name (``11n_34`` -> 11), or 99 if none."""
    digits = ""
    for ch in name.removeprefix("m"):
        if not ch.isdigit():
            break
        digits += ch
    return int(digits) if digits else 99


def knotinfo_record(name: str) -> _Prime:
    """KnotInfo data (PD code, braid word, Jones, Alexander strings) for a prime knot name."""
    try:
        return _primes(_name_crossings(name))[name]
    except KeyError:
        raise KnotNameError(f"unknown knot {name!r}: not a KnotInfo knot name") from None


def prime_names(max_crossings: int) -> list[str]:
    """KnotInfo prime knot names (without 0_1) up to the given crossing number, table order."""
    primes = _primes(max_crossings).values()
    return [p.name for p in primes if 0 < p.crossing_number <= max_crossings]


_NAME = re.compile(r"^(m?)(\d+(?:[an]_|_)\d+)$")
_NAME_HINT = "expected e.g. 0_1, 3_1, m3_1, 11n_34 or 3_1#m3_1"


def _factor_key(factor: str) -> tuple[int, int, int]:
    p = _primes(_name_crossings(factor))[factor.removeprefix("m")]
    return (p.crossing_number, p.order, factor.startswith("m"))


def _make_type(factors: Iterable[str]) -> KnotType:
    """KnotType from normalised factor names (no 0_1, no m on amphichiral factors)."""
    fs = tuple(sorted(factors, key=_factor_key))
    if not fs:
        return KnotType("0_1", (), 0, True, "0_1")
    primes = _primes(max(_name_crossings(f) for f in fs))
    mirror = tuple(
        sorted(
            (
                f
                if primes[f.removeprefix("m")].amphichiral
                else f[1:]
                if f.startswith("m")
                else "m" + f
                for f in fs
            ),
            key=_factor_key,
        )
    )
    cn = sum(primes[f.removeprefix("m")].crossing_number for f in fs)
    return KnotType("#".join(fs), fs, cn, mirror == fs, "#".join(mirror))


@functools.lru_cache(maxsize=4096)
def parse_knot_name(name: str) -> KnotType:
    """Parse ``3_1``, ``m3_1``, ``4_1``, ``3_1#m3_1``... into a canonical KnotType.

    ``m`` on an amphichiral factor is dropped (``m4_1`` -> ``4_1``), ``0_1`` factors of a
    composite are dropped, factor order is canonicalised; raises KnotNameError otherwise.
    """
    if not isinstance(name, str) or not name.strip():
        raise KnotNameError(f"bad knot name {name!r}: {_NAME_HINT}")
    factors = []
    for raw in name.split("#"):
        part = raw.strip()
        m = _NAME.match(part)
        if not m:
            raise KnotNameError(f"bad knot name {name!r}: factor {part!r} malformed; {_NAME_HINT}")
        base = m.group(2)
        prime = _primes(_name_crossings(base)).get(base)
        if prime is None:
            raise KnotNameError(f"unknown knot {name!r}: {base!r} is not in KnotInfo")
        if base == "0_1":
            continue
        factors.append(base if prime.amphichiral or not m.group(1) else "m" + base)
    return _make_type(factors)


@dataclass(frozen=True)
class KnotTable:
    """All knots up to a crossing bound, with their (Jones, Alexander) polynomials as terms."""

    max_crossings: int
    entries: tuple[tuple[KnotType, Terms, Terms], ...]
    by_jones: dict[Terms, tuple[int, ...]]


def _products(
    chiral: list[tuple[str, int, Terms, Terms]], start: int, budget: int
) -> Iterator[tuple[tuple[int, ...], Terms, Terms]]:
    """Multisets of chiral[start:] with crossing sum <= budget and their polynomial products."""
    yield (), ((0, 1),), ((0, 1),)
    for i in range(start, len(chiral)):
        if chiral[i][1] > budget:
            break
        for rest, jones, alex in _products(chiral, i, budget - chiral[i][1]):
            yield (
                (i, *rest),
                multiply_terms(chiral[i][2], jones),
                multiply_terms(chiral[i][3], alex),
            )


@functools.lru_cache(maxsize=8)
def knot_table(max_crossings: int = 7) -> KnotTable:
    """Prime knots (both chiralities) and all composites up to ``max_crossings`` crossings.

    Composite polynomials are products of the factors' ones. Built once per bound, lazily.
    """
    primes = _primes(max_crossings)
    chiral: list[tuple[str, int, Terms, Terms]] = []
    for name in prime_names(max_crossings):
        p = primes[name]
        jones = parse_terms(p.jones)
        alex = symmetrize_alexander(parse_terms(p.alexander))
        chiral.append((name, p.crossing_number, jones, alex))
        if not p.amphichiral:
            chiral.append(("m" + name, p.crossing_number, mirror_terms(jones), alex))
    entries = [
        (_make_type(chiral[i][0] for i in combo), jones, alex)
        for combo, jones, alex in _products(chiral, 0, max_crossings)
    ]
    by_jones: dict[Terms, list[int]] = {}
    for idx, (_, jones, _) in enumerate(entries):
        by_jones.setdefault(jones, []).append(idx)
    return KnotTable(max_crossings, tuple(entries), {k: tuple(v) for k, v in by_jones.items()})
