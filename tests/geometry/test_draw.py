"""Drawings: files are written, the drawn curve reads back, labels sit in their faces."""

from __future__ import annotations

import numpy as np
import pytest
from geom_states import OVERHAND, state
from PIL import Image

from knotplan.geometry.draw import (
    DrawError,
    _shapes,
    draw,
    draw_plan,
    drawing_curve,
    label_boxes,
    label_points,
)
from knotplan.geometry.embed import layout_2d
from knotplan.geometry.layout import face_at
from knotplan.geometry.recognize import recognize


@pytest.mark.parametrize(
    "moves",
    [OVERHAND, OVERHAND[:2], ("R_I+(1,l,-,ccw)", "C_T+(2,r,U,cw)"), ()],
)
def test_drawing_curve_recognises(moves):
    d = state(*moves)
    assert recognize(drawing_curve(d)) == d


def test_labels_in_their_faces():
    d = state(*OVERHAND)
    lay = layout_2d(d)
    for i, p in enumerate(label_points(d, lay)):
        assert face_at(d, lay, p) == i


DOC_STATES = [OVERHAND, OVERHAND[:2], ("R_I+(1,l,-,ccw)", "C_T+(2,r,U,cw)"), OVERHAND[:1], ()]


@pytest.mark.parametrize("moves", DOC_STATES)
def test_labels_do_not_overlap(moves):
    """Label boxes are pairwise disjoint and clear of the curve; face labels in their faces."""
    d = state(*moves)
    lay = layout_2d(d, rope=True)
    s = 2000.0
    shapes = _shapes(d, lay, 0.0, 0.0, s)
    boxes = label_boxes(shapes)
    assert len(boxes) == len(d.faces) + d.nsegments + 1
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)
    lo, hi = lay.points.min(axis=0), lay.points.max(axis=0)
    curve = np.c_[(lay.points[:, 0] - lo[0]) * s, (hi[1] - lay.points[:, 1]) * s]
    for x0, y0, x1, y1 in boxes:
        dx = np.maximum(np.maximum(x0 - curve[:, 0], curve[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - curve[:, 1], curve[:, 1] - y1), 0.0)
        assert np.hypot(dx, dy).min() > 2.0  # beyond the 3 px stroke
    faces = [sh for sh in shapes if sh.kind == "text" and sh.text.startswith("F")]
    for i, sh in enumerate(faces):
        x, y = sh.pts[0]
        assert face_at(d, lay, (lo[0] + x / s, hi[1] - y / s)) == i


def test_svg_and_png(tmp_path):
    d = state(*OVERHAND)
    svg = draw(d, tmp_path / "o.svg").read_text()
    assert svg.startswith("<svg") and "F4" in svg and svg.count("<polyline") >= 4
    png = draw(d, tmp_path / "o.png")
    assert Image.open(png).size[0] > 100


def test_plan_strip(tmp_path):
    s = [state(*OVERHAND[:k]) for k in range(4)]
    out = draw_plan(s, list(OVERHAND), [1, 8, 8], tmp_path / "p.svg").read_text()
    assert "total 17" in out
    with pytest.raises(DrawError):
        draw_plan(s, list(OVERHAND), [1], tmp_path / "p.svg")
    with pytest.raises(DrawError):
        draw(s[0], tmp_path / "p.gif")
