"""The plane layout's parts: the thickened mesh, Tutte's drawing, the crossing surgery."""

from __future__ import annotations

from geom_states import levels, sample, shadows

from knotplan.geometry.layout import build_mesh, crossing_x, mesh_string_graph
from knotplan.geometry.recognize import find_passages
from knotplan.geometry.relax import relax

LEVELS = levels(4)


def test_crossing_surgery_is_exact():
    """The right-angled X built into a relaxed drawing has exactly the state's crossings."""
    for d in sample(shadows(LEVELS[4]), 10, seed=7):
        g = mesh_string_graph(build_mesh(d, 5), d.n)
        xy = crossing_x(g, relax(g, g.pos, 100)) * 0.3
        assert len(find_passages(xy).s) == 2 * d.n
