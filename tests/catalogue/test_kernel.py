"""The numba kernel against the Python model (Diagram, moves), shadow by shadow, state by state."""

from __future__ import annotations

import numpy as np
import pytest

from knotplan.catalogue import kernel as K
from knotplan.catalogue.build import kernel_moves
from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_move, candidate_moves
from knotplan.core.notation import parse_move
from knotplan.knots.closure import closable, knot_name
from knotplan.knots.fastknot import closure_knots
from knotplan.planning.costs import load_costs
from knotplan.planning.search import predecessors

# On one xdist worker: a fresh checkout compiles the numba kernels (about a minute) once.
pytestmark = pytest.mark.xdist_group("numba-kernels")

SHADOWS = [1, 4, 30, 264, 2490, 24432]
A054993 = [1, 2, 8, 42, 260, 1796, 13396]


def straight_level():
    return np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8), np.zeros(1, np.int16)


def levels(n_max: int):
    """(word, eps, outer, parent) per level 1..n_max from the kernel."""
    w, e, o = straight_level()
    out = []
    for _ in range(n_max):
        w, e, o, p = K.children(w, e, o)
        out.append((w, e, o, p))
    return out


def diagram(w, e, o, mask: int = 0) -> Diagram:
    from knotplan.core.diagram import over_of_mask

    word = tuple(int(x) for x in w)
    return Diagram(word, over_of_mask(word, mask), tuple(int(x) for x in e), int(o))


def py_children(p: Diagram) -> list[Diagram]:
    return [apply_move(p, m).state for m in candidate_moves(p, ("C_I+",)) if m.mark == "U"]


def test_counts_a054993():
    total, outer = [1], [1]
    for w, e, o, _p in levels(6):
        total.append(len(w))
        i_out, t_out, _same = K.endpoints(w, e, o)
        outer.append(int(np.count_nonzero(i_out & t_out)))
    assert total[:6] == SHADOWS
    assert outer == A054993


def test_children_equal_the_model_through_4():
    """Every shadow, in order, is the model's C_I+(.., U, ..) child of its recorded parent
    (shadows drawn with every first passage over: the all-ones mask)."""
    prev = [Diagram.straight()]
    for n, (w, e, o, p) in enumerate(levels(4), 1):
        want = [(c, pi) for pi, par in enumerate(prev) for c in py_children(par)]
        got = [(diagram(w[j], e[j], o[j], (1 << n) - 1), int(p[j])) for j in range(len(w))]
        assert got == want
        prev = [d for d, _ in want]


def _kernel_states(n_max: int):
    """Kernel states through ``n_max`` as {state: (cost, pred state, move text, class)}."""
    from knotplan.catalogue.build import cost_tables
    from knotplan.catalogue.store import BuildSettings

    tables = cost_tables(BuildSettings(n_max))
    moves = kernel_moves(n_max)
    w, e, o = straight_level()
    prev_cost, prev_states, base = np.zeros(1), [Diagram.straight()], 0
    out = {Diagram.straight(): (0.0, None, None, None)}
    keys = K.shadow_keys(w, e, o)
    for n in range(1, n_max + 1):
        w2, e2, o2, _p = K.children(w, e, o)
        edges = K.pred_edges(w2, e2, o2)
        order = np.argsort(keys)
        idx = order[np.searchsorted(keys[order], edges["key"]).clip(0, len(keys) - 1)]
        best = K.cheapest(e2, edges, idx, *tables, prev_cost, base)
        size = 1 << n
        states = [diagram(w2[s], e2[s], o2[s], m) for s in range(len(w2)) for m in range(size)]
        packed = K.move_ids(edges, best, n)
        for i, d in enumerate(states):
            sh, rank = divmod(i, size)[0], int(best["rank"][i])
            fields = (edges[x][sh, rank] for x in ("kind", "side"))
            code = K.move_code(
                *(int(x) for x in fields),
                int(best["mark"][i]),
                *(int(edges[x][sh, rank]) for x in ("t", "io", "k")),
            )
            assert packed[i] == code
            pred = prev_states[int(best["pred"][i]) - base]
            out[d] = (float(best["cost"][i]), pred, *moves[code])
        base += len(prev_states)
        w, e, o, keys = w2, e2, o2, K.shadow_keys(w2, e2, o2)
        prev_cost, prev_states = best["cost"], states
    return out


@pytest.fixture(scope="module")
def kernel4():
    return _kernel_states(4)


def _check_states(states: dict, checked, minimal) -> None:
    """For states where ``checked(d)``: the recorded move takes the recorded predecessor to the
    state with the recorded class at the recorded cost; where also ``minimal(d)``, the cost is
    the minimum over every predecessor the model finds (``predecessors``: inverse moves, then
    forward moves)."""
    costs = load_costs()
    kinds = ("R_I+", "C_I+", "C_T+")
    for d, (cost, pred, move, cls) in states.items():
        if not checked(d):
            continue
        if pred is None:
            assert d.n == 0 and cost == 0
            continue
        step = apply_move(pred, parse_move(move))
        assert step.state == d and step.cost_class == cls
        assert cost == states[pred][0] + costs(cls)
        if minimal(d):
            assert cost == min(states[p][0] + c for _st, p, c in predecessors(d, kinds, costs))


def test_states_through_4_checked_on_the_model(kernel4):
    """All 42,081 states through 4 crossings are there; every state through 3 and a fixed
    eighth of level 4 checked, minimality for every state through 3 and a fixed 32nd of level
    4 (every state through 4, each minimal, in the slow test below)."""
    assert len(kernel4) == 42081
    _check_states(
        kernel4,
        lambda d: d.n <= 3 or hash(d.word) % 8 == 0,
        lambda d: d.n <= 3 or hash(d.word) % 32 == 0,
    )


@pytest.mark.slow
def test_every_state_through_4_minimal(kernel4):
    _check_states(kernel4, lambda d: True, lambda d: True)


def test_knot_kernel_equals_knot_type_through_4():
    for n, (w, e, o, _p) in enumerate(levels(4), 1):
        i_out, t_out, _same = K.endpoints(w, e, o)
        rows = np.nonzero(i_out & t_out)[0]
        names, ids = closure_knots(w[rows], e[rows])
        for j, s in enumerate(rows):
            for m in range(1 << n):
                d = diagram(w[s], e[s], o[s], m)
                assert closable(d)
                assert names[ids[j, m]] == knot_name(d)


@pytest.mark.slow
def test_knot_kernel_equals_knot_type_level_5():
    w, e, o, _p = levels(5)[-1]
    i_out, t_out, _same = K.endpoints(w, e, o)
    rows = np.nonzero(i_out & t_out)[0]
    names, ids = closure_knots(w[rows], e[rows])
    for j, s in enumerate(rows):
        for m in range(32):
            assert names[ids[j, m]] == knot_name(diagram(w[s], e[s], o[s], m))
