"""knotplan: knot-state explorer and planner for robot string tying.

Built from Sakuma et al.'s Face List paper: string states as P-data + Face List, shape operations
(Reidemeister moves and Cross of an endpoint), minimum-cost plans, and their execution on a
simulated arm. The names below are the library's front door; each lives in its layer
(``knotplan.core``, ``knotplan.knots``, ``knotplan.planning``, ``knotplan.catalogue``,
``knotplan.geometry``, ``knotplan.io``, ``knotplan.sim``; see docs/architecture.md).

>>> import knotplan
>>> best = knotplan.plan(knotplan.Diagram.straight(), knotplan.load_target("overhand"))[0]
>>> best.total, str(best.first_move)
(17.0, 'R_I+(1,l,-,ccw)')
"""

from knotplan.core.canonical import canonical, canonical_code, from_code
from knotplan.core.describe import describe
from knotplan.core.diagram import Diagram
from knotplan.core.moves import Move, Step, apply_move, apply_moves, legal_steps
from knotplan.core.notation import format_code, parse_move, parse_moves
from knotplan.errors import KnotplanError, NoPlanError, SearchLimitError
from knotplan.planning.costs import CostModel, load_costs
from knotplan.planning.plan import Plan, PlanStep, read_plan
from knotplan.planning.search import knot_goal, plan
from knotplan.planning.targets import load_target, resolve_state, target_names

__version__ = "0.1.0"

__all__ = [
    "CostModel",
    "Diagram",
    "KnotplanError",
    "Move",
    "NoPlanError",
    "Plan",
    "PlanStep",
    "SearchLimitError",
    "Step",
    "apply_move",
    "apply_moves",
    "canonical",
    "canonical_code",
    "describe",
    "format_code",
    "from_code",
    "knot_goal",
    "legal_steps",
    "load_costs",
    "load_target",
    "parse_move",
    "parse_moves",
    "plan",
    "read_plan",
    "resolve_state",
    "target_names",
]
