"""Drawings: files are written, the drawn curve reads back, labels sit in their faces."""

from __future__ import annotations

import pytest
from geom_states import OVERHAND, state
from PIL import Image

from knotplan.draw import DrawError, draw, draw_plan, drawing_curve, label_points
from knotplan.embed import face_at, layout_2d
from knotplan.recognize import recognize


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
