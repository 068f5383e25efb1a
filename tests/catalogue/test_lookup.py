"""Tests for knotplan.catalogue.lookup: a catalogue never changes a plan's answer."""


def test_catalogue_never_changes_the_answer(tmp_path):
    from knotplan.catalogue.lookup import plan_with_catalogue
    from knotplan.catalogue.store import BuildSettings, build_catalogue, open_catalogue
    from knotplan.core.diagram import Diagram
    from knotplan.core.notation import parse_code
    from knotplan.planning.costs import load_costs
    from knotplan.planning.search import plan

    path = tmp_path / "c.sqlite"
    build_catalogue(BuildSettings(3), path)
    conn = open_catalogue(path)
    codes = [r[0] for r in conn.execute("SELECT code FROM states ORDER BY code LIMIT 40")]
    conn.close()
    codes.append("po:1U2L3U1L2U3L:---:1")
    for code in codes:
        target, _ = parse_code(code)
        fast = plan_with_catalogue(path, Diagram.straight(), target, cost=load_costs())[0]
        slow = plan(Diagram.straight(), target)[0]
        assert fast.total == slow.total
        assert fast.end == target
