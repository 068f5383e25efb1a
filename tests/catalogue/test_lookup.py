"""Tests for knotplan.catalogue.lookup: a catalogue never changes a plan's answer."""

import pytest

from knotplan.catalogue.build import build_catalogue
from knotplan.catalogue.lookup import plan_with_catalogue
from knotplan.catalogue.read import query
from knotplan.catalogue.store import BuildSettings, open_catalogue
from knotplan.core.diagram import Diagram
from knotplan.core.notation import parse_code
from knotplan.planning.costs import load_costs
from knotplan.planning.search import knot_goal, plan

# On one xdist worker: a fresh checkout compiles the numba kernels (about a minute) once.
pytestmark = pytest.mark.xdist_group("numba-kernels")


def test_catalogue_never_changes_the_answer(tmp_path):
    path = tmp_path / "c.catalogue"
    build_catalogue(BuildSettings(3), path)
    codes = sorted(r["code"] for r in query(open_catalogue(path), limit=None))[:40]
    codes.append("po:1U2L3U1L2U3L:---:1")
    for code in codes:
        target, _ = parse_code(code)
        fast = plan_with_catalogue(path, Diagram.straight(), target, cost=load_costs())[0]
        slow = plan(Diagram.straight(), target)[0]
        assert fast.total == slow.total
        assert fast.end == target


def test_knot_plans_from_the_catalogue(tmp_path):
    """plan --knot K --catalog: the cheapest stored kink-free state with closure K, at the
    search's cost, for every knot type the catalogue holds within the bound."""
    path = tmp_path / "c5.catalogue"
    build_catalogue(BuildSettings(5), path)
    for name, bound in (("3_1", 5), ("m3_1", 4), ("4_1", 5), ("0_1", 2)):
        goal = knot_goal(name)
        fast = plan_with_catalogue(
            path, Diagram.straight(), goal, cost=load_costs(), max_crossings=bound
        )[0]
        slow = plan(Diagram.straight(), goal, max_crossings=bound)[0]
        assert fast.total == slow.total and goal(fast.end)


def test_a_model_with_refined_prices_is_answered_by_the_search(tmp_path):
    """A catalogue prices by class: it cannot be built with a model that prices a refined key
    apart, and a catalogue built with Table I does not answer for such a model."""
    import pytest

    from knotplan.errors import CatalogueError

    refined = load_costs().with_costs({"RM_I+(in):inner": 50.0})
    with pytest.raises(CatalogueError, match=r"prices RM_I\+\(in\):inner apart"):
        BuildSettings(2, costs=refined).check()
    path = tmp_path / "c.catalogue"
    build_catalogue(BuildSettings(2), path)
    target, _ = parse_code("po:1U2U2L1L:-+:1")  # an inner twist beside the first kink
    (got,) = plan_with_catalogue(path, Diagram.straight(), target, cost=refined)
    assert got.total == plan(Diagram.straight(), target, cost=refined)[0].total > 2
