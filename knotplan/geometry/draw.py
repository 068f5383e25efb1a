"""Draw states like the paper's figures: SVG (written by hand) or PNG (pillow).

A drawing shows the smooth curve of :func:`knotplan.geometry.embed.layout_2d` with a gap in the
under strand at every crossing, segment numbers with direction arrows, face labels ``F1..`` (outer
last, in ``d.faces`` order), and the initial endpoint ``I`` as a filled dot (``T`` as an open one).
:func:`drawing_curve` is the 3D chain behind a drawing: it recognises back to the state.

Regenerate the docs figures: ``python -m knotplan.geometry.draw docs/img``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.errors import KnotplanError
from knotplan.files import atomic_path
from knotplan.geometry.embed import layout_2d
from knotplan.geometry.layout import BUMP, Layout, crossing_heights, face_at
from knotplan.geometry.recognize import find_passages

__all__ = ["DrawError", "draw", "draw_plan", "drawing_curve", "label_boxes", "label_points"]

GAP = 0.012  # m of arc either side of an under passage left blank
PX_PER_M = 2000.0  # drawing scale
MARGIN = 40.0  # px


class DrawError(KnotplanError):
    """A drawing request that cannot be met (unknown file type, mismatched plan lists)."""


@dataclass(frozen=True)
class _Shape:
    kind: str  # "line" (polyline), "dot", "ring", "text", "poly"
    pts: tuple[tuple[float, float], ...]
    text: str = ""
    size: float = 14.0


def drawing_curve(d: Diagram) -> np.ndarray:
    """The (N,3) chain a drawing of ``d`` shows (xy as drawn, z with the over strand raised)."""
    lay = layout_2d(d, rope=True)
    return np.c_[lay.points, crossing_heights(d, lay, BUMP)]


def label_points(d: Diagram, lay: Layout, grid: int = 48) -> list[tuple[float, float]]:
    """For each face in ``d.faces`` order, the grid point inside it farthest from the curve."""
    lo, hi = lay.points.min(axis=0), lay.points.max(axis=0)
    cands = _face_candidates(d, lay, math.inf, grid)
    return [c[0] if c else (float(lo[0]), float(hi[1])) for c in cands]


def _box(c: tuple[float, float], text: str, size: float) -> tuple[float, float, float, float]:
    """Pixel box (x0, y0, x1, y1) of ``text`` centred at ``c`` (generous for the default font)."""
    w, h = 0.62 * size * len(text) + 4.0, size + 4.0
    return (c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2)


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _box_clear(box, curve_px: np.ndarray) -> float:
    """Least distance (px) from the curve's points to the box."""
    dx = np.maximum(np.maximum(box[0] - curve_px[:, 0], curve_px[:, 0] - box[2]), 0.0)
    dy = np.maximum(np.maximum(box[1] - curve_px[:, 1], curve_px[:, 1] - box[3]), 0.0)
    return float(np.hypot(dx, dy).min())


def _place(
    cands: list[tuple[float, float]], text: str, size: float, placed: list, curve_px: np.ndarray
) -> tuple[float, float]:
    """The first candidate whose box is clear of the curve (4 px) and of the boxes placed so
    far; else the one farthest from trouble. The box is appended to ``placed``."""
    best, best_score = cands[0], -math.inf
    for c in cands:
        box = _box(c, text, size)
        hit = sum(_overlap(box, p) for p in placed)
        clear = _box_clear(box, curve_px)
        if hit == 0 and clear >= LABEL_CLEAR:
            best = c
            break
        score = min(clear, LABEL_CLEAR) - 100.0 * hit
        if score > best_score:
            best, best_score = c, score
    placed.append(_box(best, text, size))
    return best


LABEL_CLEAR = 4.0  # px: least gap between a label's box and the curve
ARROW = 6.0  # px: half-length of a direction arrowhead
SEG_SIZE, FACE_SIZE = 13.0, 15.0  # px: font sizes of segment numbers and face labels


def _face_candidates(d: Diagram, lay: Layout, cap: float, grid: int = 48) -> list[list]:
    """Per face (``d.faces`` order), grid points inside it, best first: farthest from the curve
    up to ``cap`` (m), then nearest the middle of the drawing (so the outer label stays close)."""
    p = lay.points
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = 0.06 * float((hi - lo).max())
    xs = np.linspace(lo[0] - pad, hi[0] + pad, grid)
    ys = np.linspace(lo[1] - pad, hi[1] + pad, grid)
    cand = np.array([(x, y) for y in ys for x in xs])
    dist = np.full(len(cand), np.inf)
    for chunk in np.array_split(np.arange(len(p)), max(1, len(p) // 200)):
        dd = np.hypot(*(cand[:, None, :] - p[None, chunk, :]).transpose(2, 0, 1))
        dist = np.minimum(dist, dd.min(axis=1))
    pas = find_passages(p)
    mid = 0.5 * (lo + hi)
    per: list[list] = [[] for _ in d.faces]
    for c, dc in zip(cand, dist, strict=True):
        fi = face_at(d, lay, (float(c[0]), float(c[1])), pas)
        per[fi].append(
            (-min(float(dc), cap), float(np.hypot(*(c - mid))), (float(c[0]), float(c[1])))
        )
    return [[c for _, _, c in sorted(f)] for f in per]


def _shapes(d: Diagram, lay: Layout, ox: float, oy: float, s: float) -> list[_Shape]:
    """Drawing primitives in pixel coordinates (y down) for one state."""
    p = lay.points
    lo, hi = p.min(axis=0), p.max(axis=0)

    def px(q) -> tuple[float, float]:
        return (ox + (float(q[0]) - lo[0]) * s, oy + (hi[1] - float(q[1])) * s)

    arc = lay.arc
    keep = np.ones(len(p), dtype=bool)
    for q, sq in enumerate(lay.passage_s):
        if not d.over[q]:
            keep &= np.abs(arc - sq) > GAP
    shapes: list[_Shape] = []
    runs = np.split(np.arange(len(p)), np.flatnonzero(np.diff(keep.astype(int)) != 0) + 1)
    for run in runs:
        if keep[run[0]] and len(run) > 1:
            shapes.append(_Shape("line", tuple(px(p[i]) for i in run)))
    curve_px = np.array([px(q) for q in p])
    placed: list[tuple[float, float, float, float]] = []
    labels: list[_Shape] = []
    for i, cands in enumerate(_face_candidates(d, lay, 22.0 / s)):
        text = f"F{i + 1}"
        c = _place([px(q) for q in cands] or [px(lo)], text, FACE_SIZE, placed, curve_px)
        labels.append(_Shape("text", (c,), text, FACE_SIZE))
    ring = [(math.cos(t), math.sin(t)) for t in np.linspace(0, 2 * math.pi, 16, endpoint=False)]
    c0 = px(p[0])
    cands = [(c0[0] + r * u, c0[1] + r * v) for r in (14.0, 20.0, 28.0) for u, v in ring]
    c = _place(cands, "I", SEG_SIZE, placed, curve_px)
    labels.append(_Shape("text", (c,), "I", SEG_SIZE))
    # Segment numbers beside direction arrows; an arrow near each segment's arc midpoint.
    bounds = np.r_[0.0, lay.passage_s, arc[-1]]
    for k in range(d.nsegments):
        a0, a1 = bounds[k], bounds[k + 1]
        mid = 0.5 * (a0 + a1)
        i = int(np.clip(np.searchsorted(arc, mid), 1, len(p) - 2))
        tip, base, t, nrm = _frame(curve_px, i)
        shapes.append(
            _Shape(
                "poly",
                (
                    tuple(tip),
                    tuple(base + nrm * ARROW * 0.7),
                    tuple(base - nrm * ARROW * 0.7),
                ),
            )
        )
        placed.append((*(np.minimum(tip, base) - ARROW), *(np.maximum(tip, base) + ARROW)))
        cands = []
        for f in (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8):
            j = int(np.clip(np.searchsorted(arc, a0 + f * (a1 - a0)), 1, len(p) - 2))
            _, _, _, nj = _frame(curve_px, j)
            for off in (14.0, 20.0, 28.0):
                for sgn in (1.0, -1.0):
                    q = curve_px[j] + sgn * off * nj
                    cands.append((float(q[0]), float(q[1])))
        text = str(k + 1)
        c = _place(cands, text, SEG_SIZE, placed, curve_px)
        labels.append(_Shape("text", (c,), text, SEG_SIZE))
    shapes.append(_Shape("dot", (px(p[0]),), size=5.0))
    shapes.append(_Shape("ring", (px(p[-1]),), size=4.0))
    return shapes + labels


def _frame(curve_px: np.ndarray, i: int):
    """Arrow tip and base at curve point ``i`` (pixels), unit tangent and normal there."""
    t = curve_px[i + 1] - curve_px[i - 1]
    t = t / max(math.hypot(*t), 1e-12)
    nrm = np.array([-t[1], t[0]])
    return curve_px[i] + t * ARROW, curve_px[i] - t * ARROW, t, nrm


def label_boxes(shapes: list[_Shape]) -> list[tuple[float, float, float, float]]:
    """Pixel boxes of the text labels of a drawing (for tests: pairwise disjoint)."""
    return [_box(sh.pts[0], sh.text, sh.size) for sh in shapes if sh.kind == "text"]


def _extent(lay: Layout) -> tuple[float, float]:
    span = lay.points.max(axis=0) - lay.points.min(axis=0)
    return float(span[0]), float(span[1])


def _svg(shapes: list[_Shape], w: float, h: float) -> str:
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0f}" height="{h:.0f}" '
        f'viewBox="0 0 {w:.0f} {h:.0f}">',
        f'<rect width="{w:.0f}" height="{h:.0f}" fill="white"/>',
    ]
    for sh in shapes:
        if sh.kind == "line":
            pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in sh.pts)
            out.append(
                f'<polyline points="{pts}" fill="none" stroke="black" stroke-width="3" '
                'stroke-linecap="round" stroke-linejoin="round"/>'
            )
        elif sh.kind == "poly":
            pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in sh.pts)
            out.append(f'<polygon points="{pts}" fill="#c03030"/>')
        elif sh.kind in ("dot", "ring"):
            (x, y) = sh.pts[0]
            fill = "black" if sh.kind == "dot" else "white"
            out.append(
                f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{sh.size:.1f}" fill="{fill}" '
                'stroke="black" stroke-width="2"/>'
            )
        else:
            (x, y) = sh.pts[0]
            text = sh.text.replace("&", "&amp;").replace("<", "&lt;")
            out.append(
                f'<text x="{x:.1f}" y="{y:.1f}" font-family="sans-serif" '
                f'font-size="{sh.size:.0f}" text-anchor="middle" '
                f'dominant-baseline="middle">{text}</text>'
            )
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _png(shapes: list[_Shape], w: float, h: float, path: Path) -> None:
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGB", (int(math.ceil(w)), int(math.ceil(h))), "white")
    dr = ImageDraw.Draw(img)
    fonts: dict[float, object] = {}
    for sh in shapes:
        if sh.kind == "line":
            dr.line(list(sh.pts), fill="black", width=3, joint="curve")
        elif sh.kind == "poly":
            dr.polygon(list(sh.pts), fill=(192, 48, 48))
        elif sh.kind in ("dot", "ring"):
            (x, y), r = sh.pts[0], sh.size
            fill = "black" if sh.kind == "dot" else "white"
            dr.ellipse([x - r, y - r, x + r, y + r], fill=fill, outline="black", width=2)
        else:
            if sh.size not in fonts:
                try:
                    fonts[sh.size] = ImageFont.load_default(size=sh.size)
                except TypeError:
                    fonts[sh.size] = ImageFont.load_default()
            dr.text(sh.pts[0], sh.text, fill="black", font=fonts[sh.size], anchor="mm")
    img.save(path)


def _write(shapes: list[_Shape], w: float, h: float, path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower() not in (".svg", ".png"):
        raise DrawError(f"{path}: drawing must be .svg or .png")
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".svg":
            tmp.write_text(_svg(shapes, w, h), encoding="utf-8")
        else:
            _png(shapes, w, h, tmp)
    return path


def draw(d: Diagram, path: str | Path) -> Path:
    """Draw one state to ``path`` (``.svg`` or ``.png``)."""
    lay = layout_2d(d, rope=True)
    ex, ey = _extent(lay)
    shapes = _shapes(d, lay, MARGIN, MARGIN, PX_PER_M)
    return _write(shapes, ex * PX_PER_M + 2 * MARGIN, ey * PX_PER_M + 2 * MARGIN, path)


def draw_plan(states: list[Diagram], moves: list, costs: list[float], path: str | Path) -> Path:
    """A strip of states with the move that led to each and its cost underneath (Fig. 8/11)."""
    if len(moves) != len(states) - 1 or len(costs) != len(moves):
        raise DrawError("draw_plan needs one move and one cost per state after the first")
    cell = 300.0
    shapes: list[_Shape] = []
    total = 0.0
    for i, d in enumerate(states):
        lay = layout_2d(d, rope=True)
        ex, ey = _extent(lay)
        s = (cell - 2 * MARGIN) / max(ex, ey, 1e-9)
        ox = i * cell + MARGIN + (cell - 2 * MARGIN - ex * s) / 2
        oy = MARGIN + (cell - 2 * MARGIN - ey * s) / 2
        shapes += _shapes(d, lay, ox, oy, s)
        if i == 0:
            caption, sub = "start", ""
        else:
            total += float(costs[i - 1])
            caption = str(moves[i - 1])
            sub = f"cost {costs[i - 1]:g}   total {total:g}"
        shapes.append(_Shape("text", ((i * cell + cell / 2, cell + 10),), caption, 14.0))
        if sub:
            shapes.append(_Shape("text", ((i * cell + cell / 2, cell + 32),), sub, 13.0))
        if i:
            x, y = i * cell, cell / 2
            a = 0.02 * cell
            shapes.append(_Shape("poly", ((x + a, y), (x - a, y - 0.6 * a), (x - a, y + 0.6 * a))))
    return _write(shapes, cell * len(states), cell + 50, path)


def _docs(outdir: str) -> None:
    """Write the figures of ``docs/geometry.md`` (SVG and PNG) into ``outdir``."""
    from knotplan.core.moves import apply_moves
    from knotplan.core.notation import parse_moves

    figs = {
        "overhand": ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"],
        "check2-A": ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)"],
        "check2-C": ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,cw)"],
    }
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    for name, ms in figs.items():
        steps = apply_moves(Diagram.straight(), parse_moves(ms))
        for ext in ("svg", "png"):
            draw(steps[-1].state, out / f"{name}.{ext}")
        print(f"{name}: {steps[-1].state.face_list_text()}")
    steps = apply_moves(Diagram.straight(), parse_moves(figs["overhand"]))
    states = [Diagram.straight()] + [s.state for s in steps]
    draw_plan(states, [s.move for s in steps], [1, 8, 8], out / "overhand-plan.svg")
    draw_plan(states, [s.move for s in steps], [1, 8, 8], out / "overhand-plan.png")


if __name__ == "__main__":
    _docs(sys.argv[1] if len(sys.argv) > 1 else "docs/img")
