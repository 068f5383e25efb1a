"""Realise a state as a rope-like 3D point chain (and a 2D layout for drawing).

Method (details and guaranteed numbers in ``docs/geometry.md``): Tutte's embedding of the
thickened diagram (:mod:`knotplan.geometry.layout`) is relaxed by steps that keep it planar
(:mod:`knotplan.geometry.relax`); the string polyline is smoothed (cubic B-spline), scaled to
rope size, resampled, and the over strand is raised by a smooth bump at every crossing. By
default the relaxed drawing behind that layout is then faired at rope scale for clearance and
bend radius (:mod:`knotplan.geometry.rope`); ``embed_with_quality`` reports what was achieved.
The result is checked by :func:`knotplan.geometry.recognize.recognize`; a chain that does not
read back raises :class:`EmbedError`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.errors import KnotplanError
from knotplan.geometry.layout import (
    BOX,
    BUMP,
    ROPE_LENGTH,
    SPACING,
    SPLINE_PER,
    SUBDIV,
    Layout,
    LayoutBroken,
    StringGraph,
    bspline,
    build_mesh,
    chain_metrics,
    crossing_heights,
    crossing_x,
    finish_layout,
    mesh_string_graph,
    resample,
    straight_curve,
)
from knotplan.geometry.recognize import RecognitionError, find_passages, recognize
from knotplan.geometry.relax import relax
from knotplan.geometry.rope import (
    ROPE_BEND_RADIUS,
    ROPE_CLEARANCE,
    ROPE_MAX_LENGTH,
    rope_layout,
)

__all__ = [
    "EmbedError",
    "EmbedWarning",
    "Layout",
    "RopeQuality",
    "chain_metrics",
    "clear_layout_cache",
    "embed",
    "embed_with_quality",
    "layout_2d",
]


class EmbedError(KnotplanError):
    """No chain meeting the stated clearance/curvature could be built for this state."""


def layout_2d(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    rope: bool = True,
    max_length: float | None = None,
) -> Layout:
    """A smooth planar curve realising ``d``'s shadow (a sphere state gets face 0 as outer).

    ``rope`` (default): the plain layout's drawing faired at rope scale (:func:`rope_layout`),
    grown up to ``max_length`` (default ``max(ROPE_MAX_LENGTH, length)``) to meet the rope bounds.
    Plain: candidates, best first, the first that reads back as ``d``'s shadow wins: the relaxed
    layout smoothed by a B-spline; the same with right-angled crossings built in; the relaxed
    polyline with built-in crossings; Tutte's polyline with built-in crossings. The last two are
    correct by construction (see :func:`crossing_x`).
    """
    outer = d.outer if d.outer is not None else min(d.faces_raw[0])
    top = _max_length(length, max_length) if rope else ROPE_MAX_LENGTH
    return _layout_cached(d.word, d.eps, outer, spacing, length, rope, top)


def _max_length(length: float, max_length: float | None) -> float:
    """How long a rope layout may grow: ``max_length``, by default ``max(ROPE_MAX_LENGTH,
    length)``; :class:`EmbedError` if it is not a finite number of at least ``length``."""
    if max_length is None:
        return max(ROPE_MAX_LENGTH, length)
    if not (math.isfinite(max_length) and max_length >= length):
        raise EmbedError(f"max length {max_length} m must be a number of at least {length} m")
    return float(max_length)


def clear_layout_cache() -> None:
    """Forget the layouts computed so far (they are cached by shadow, up to 8192 of each kind):
    for measuring cold timings, or after changing a module constant in a test."""
    _layout_cached.cache_clear()
    _plain_cached.cache_clear()


@lru_cache(maxsize=8192)
def _layout_cached(
    word,
    eps,
    outer,
    spacing: float,
    length: float,
    rope: bool = False,
    max_length: float = ROPE_MAX_LENGTH,
) -> Layout:
    if not rope:
        return _plain_cached(word, eps, outer, spacing, length)[0]
    lay, g, pos = _plain_cached(word, eps, outer, spacing, length)
    over = tuple(q == d_first for q, d_first in _first_passages(word))
    d = Diagram(word, over, eps, outer)
    return rope_layout(d, lay, g, pos, spacing, length, max_length)


@lru_cache(maxsize=8192)
def _plain_cached(
    word, eps, outer, spacing: float, length: float
) -> tuple[Layout, StringGraph | None, np.ndarray | None]:
    """The plain layout, with the string graph and the positions it was drawn from."""
    over = tuple(q == d_first for q, d_first in _first_passages(word))
    d = Diagram(word, over, eps, outer)
    if d.n == 0:
        pts = resample(straight_curve(length, BOX), spacing)
        pas = find_passages(pts)
        return Layout(pts, pas.s, np.zeros((0, 2)), pas.arc, (None,), "straight"), None, None
    g = mesh_string_graph(build_mesh(d, SUBDIV), d.n)
    why = ""
    pos = g.pos
    for steps in RELAX_STAGES:
        pos = relax(g, pos, steps)
        for name in CANDIDATES:
            try:
                lay = _candidate(d, g, pos, name, spacing, length)
                if recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d:
                    return lay, g, pos
                why = f"{name}: curve reads back as a different shadow"
            except (RecognitionError, LayoutBroken) as exc:
                why = f"{name}: {exc}"
    try:  # last resort: Tutte's drawing itself (exact, but often with tiny features)
        lay = _candidate(d, g, g.pos, "tutte-x", spacing, length)
        if recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d:
            return lay, g, g.pos
    except (RecognitionError, LayoutBroken) as exc:
        why = f"tutte-x: {exc}"
    raise EmbedError(f"no layout found for this state ({why})")


CANDIDATES = ("smooth", "smooth-x", "relaxed-x")
RELAX_STAGES = (100, 200, 400)  # relaxation steps before each round of candidates


def _candidate(
    d: Diagram, g: StringGraph, pos: np.ndarray, name: str, spacing: float, length: float
) -> Layout:
    """One candidate layout (see :func:`layout_2d`), scaled to ``length`` within ``BOX``."""
    if name == "smooth":
        curve = bspline(pos[g.poly], SPLINE_PER)
    elif name == "smooth-x":
        curve = bspline(crossing_x(g, pos, 4), SPLINE_PER // 2)
    else:
        curve = crossing_x(g, pos)
    exact = name.endswith("-x") and not name.startswith("smooth")
    return finish_layout(d, curve, name, spacing, length, BOX, exact)


def _first_passages(word):
    seen: set[int] = set()
    for q, c in enumerate(word):
        yield q, q if c not in seen else -1
        seen.add(c)


@dataclass(frozen=True)
class RopeQuality:
    """What an embedded chain achieves (metres): see :func:`chain_metrics`."""

    clearance: float
    bend_radius: float
    length: float

    @property
    def rope_like(self) -> bool:
        """Whether the rope bounds ``ROPE_CLEARANCE`` and ``ROPE_BEND_RADIUS`` hold."""
        return self.clearance >= ROPE_CLEARANCE and self.bend_radius >= ROPE_BEND_RADIUS

    def __str__(self) -> str:
        met = "met" if self.rope_like else "NOT met"
        return (
            f"clearance {self.clearance * 1e3:.1f} mm, bend radius {self.bend_radius * 1e3:.1f} mm,"
            f" length {self.length:.3f} m (rope bounds {ROPE_CLEARANCE * 1e3:.0f} mm /"
            f" {ROPE_BEND_RADIUS * 1e3:.0f} mm {met})"
        )


class EmbedWarning(UserWarning):
    """The default embedding of a state is correct but misses the rope bounds."""


def embed_with_quality(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    bump: float = BUMP,
    check: bool = True,
    rope: bool | None = None,
    max_length: float | None = None,
) -> tuple[np.ndarray, RopeQuality]:
    """An (N,3) chain (metres, from I) realising ``d`` (z the rope centre height), and its quality.

    ``rope=None`` (default): the rope layout (:func:`layout_2d`), the bounds reported, not
    enforced; ``rope=True``: the same, but :class:`EmbedError` unless ``RopeQuality.rope_like``;
    ``rope=False``: the plain layout (recognition only, faster). With ``check`` the chain must
    recognise back to ``d``, else :class:`EmbedError`.

    ``max_length`` (m, default ``max(ROPE_MAX_LENGTH, length)``): how long a rope layout may grow
    to meet the bounds. Beyond ``ROPE_MAX_LENGTH`` (for a longer rope) a layout that misses them
    at 1.0 m is grown to the shortest length found (a search, not a proven minimum) at which
    it meets both (within a square of ``ROPE_BOX`` per metre); ``RopeQuality.length`` reports
    the length used. :class:`EmbedError` if ``max_length`` is not a finite number of at least
    ``length``.
    """
    top = _max_length(length, max_length)
    lay = layout_2d(d, spacing=spacing, length=length, rope=rope is not False, max_length=top)
    chain = np.c_[lay.points, crossing_heights(d, lay, bump)]
    if check:
        try:
            back = recognize(chain, surface=d.surface)
        except RecognitionError as exc:
            raise EmbedError(f"embedded chain does not recognise: {exc}") from None
        if back != d:
            raise EmbedError("embedded chain recognises as a different state")
    quality = RopeQuality(**chain_metrics(chain, lay.passage_s))
    if rope and not quality.rope_like:
        raise EmbedError(f"layout too tight: {quality}")
    return chain, quality


def embed(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    bump: float = BUMP,
    check: bool = True,
    rope: bool | None = None,
    max_length: float | None = None,
) -> np.ndarray:
    """The chain of :func:`embed_with_quality`; by default an :class:`EmbedWarning` says the
    achieved clearance and bend radius when the rope bounds are not met."""
    chain, quality = embed_with_quality(
        d,
        spacing=spacing,
        length=length,
        bump=bump,
        check=check,
        rope=rope,
        max_length=max_length,
    )
    if rope is None and not quality.rope_like:
        warnings.warn(f"embed {d.word}: {quality}", EmbedWarning, stacklevel=2)
    return chain
