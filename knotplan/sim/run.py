"""The paper's closed loop in simulation: plan, execute one primitive, recognise, replan.

:func:`run` glues the library together: the start state is laid out as a rope
(:func:`knotplan.geometry.embed.embed` unless it is straight), the planner
(:func:`knotplan.planning.search.plan`) gives the cheapest plan to the goal, every primitive is
executed on the simulated RV-6SL (:mod:`knotplan.sim.primitives`), the rope is recognised with the
real recogniser (:func:`knotplan.geometry.recognize.recognize`) and compared, as a canonical code
(P-data *and* Face List), with the state the plan expects. On a mismatch the planner is called
again from the recognised state (bounded by ``max_retries``), as the paper's loop does.

Only moves the simulator can perform are planned (:data:`SIM_MOVES`).
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from knotplan.core.canonical import canonical_code, from_code
from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_moves, cost_key
from knotplan.core.notation import parse_move
from knotplan.errors import KnotplanError, NoPlanError
from knotplan.geometry.recognize import recognize_code
from knotplan.planning.costs import CostModel, load_costs
from knotplan.planning.plan import Plan
from knotplan.planning.search import KnotGoal, knot_goal, plan, successors
from knotplan.planning.targets import load_target, resolve_state, target_names
from knotplan.sim.execute import (
    PARK,
    ExecutionResult,
    PlannedRun,
    RunSettings,
    execute_moves,
    place_chain,
)
from knotplan.sim.primitives import plan_is_executable, plan_problems

__all__ = [
    "INCREASING",
    "K_BEST",
    "NO_MOTION",
    "SIM_MOVES",
    "PlannedRun",
    "RunError",
    "arm_costs",
    "crossings_under_carries",
    "recognize_code",
    "feasible",
    "initial_plan",
    "measured_steps",
    "plan_warnings",
    "planned_from_plan",
    "planned_problems",
    "planning_goal",
    "replan",
    "resolve_goal",
    "run",
    "start_points",
]

#: Move kinds with a physical primitive (used when planning and replanning; plans with the
#: weak ones, :func:`knotplan.sim.primitives.weak_reason`, are left out by :func:`feasible`).
SIM_MOVES: tuple[str, ...] = ("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-")
#: The paper's moves, which only add crossings (tried first when planning and replanning).
INCREASING: tuple[str, ...] = ("R_I+", "C_I+", "C_T+")
#: How many of the cheapest plans are searched for one the simulator can execute.
K_BEST = 12
#: Time limit (s) of one replanning search.
REPLAN_SECONDS = 20.0


class RunError(KnotplanError):
    """A run that cannot be started: bad start/goal, no plan, a start that cannot be laid out."""


def resolve_goal(target: str | Diagram | KnotGoal | None, knot: str | None = None):
    """A goal from a state (name, code or Diagram) or a knot type name (``4_1``)."""
    if (target is None) == (knot is None):
        raise RunError("give exactly one goal: a target state or a knot type")
    if knot is not None:
        try:
            return knot_goal(knot)
        except ValueError as exc:  # knottable.KnotNameError is not a KnotplanError
            raise RunError(str(exc)) from None
    if isinstance(target, (Diagram, KnotGoal)):
        return target
    return resolve_state(target)


def start_points(start: Diagram) -> np.ndarray:
    """Link-centre chain (metres, table frame) for the start state (embedded unless straight)."""
    from knotplan.sim.execute import straight_rope

    if start.n == 0:
        return straight_rope()
    from knotplan.geometry.embed import embed

    return place_chain(embed(start))


#: Cost keys (:func:`knotplan.core.moves.cost_key`) of moves the arm has no motion for; every
#: cost model is used with these forbidden (:func:`arm_costs`).
NO_MOTION: tuple[str, ...] = ("RM_I+(out):inner",)


def arm_costs(cost: CostModel) -> CostModel:
    """``cost`` with the moves the arm cannot make forbidden (:data:`NO_MOTION`)."""
    return cost.forbidding(NO_MOTION)


def measured_steps(cost: CostModel | None, start: Diagram, moves: Sequence[str]) -> set[int]:
    """Indices of the moves of a plan from ``start`` whose price ``cost`` measured on the arm
    (:attr:`~knotplan.planning.costs.CostModel.measured`): how seldom such a move comes out is
    in the plan's cost, so :func:`~knotplan.sim.primitives.plan_problems` does not filter it."""
    if cost is None or not cost.measured:
        return set()
    return _measured(cost, start, apply_moves(start, [parse_move(t) for t in moves]))


def _measured(cost: CostModel | None, start: Diagram, steps: Sequence) -> set[int]:
    """:func:`measured_steps` of steps already applied (``move``, ``cost_class``, ``state``)."""
    if cost is None or not cost.measured:
        return set()
    befores = [start, *(st.state for st in steps)][: len(steps)]
    return {
        i
        for i, (d, st) in enumerate(zip(befores, steps, strict=True))
        if cost_key(d, st.move, st.cost_class) in cost.measured
    }


def _executable(cost: CostModel | None, start: Diagram, moves: Sequence[str], segs) -> bool:
    return plan_is_executable(moves, segs, measured_steps(cost, start, moves))


def feasible(p: Plan, cost: CostModel | None = None) -> bool:
    """The simulator can execute ``p`` (:func:`knotplan.sim.primitives.plan_is_executable`;
    moves ``cost`` measured are priced, not filtered)."""
    states = [p.start, *(st.state for st in p.steps)]
    moves = [str(st.move) for st in p.steps]
    segs = [d.nsegments for d in states[:-1]]
    return plan_is_executable(moves, segs, _measured(cost, p.start, p.steps))


def planned_problems(
    start: Diagram, planned: PlannedRun, cost: CostModel | None = None
) -> list[tuple[int, str]]:
    """``(index, reason)`` for the moves of a given plan that the simulator cannot be expected
    to do (:func:`knotplan.sim.primitives.plan_problems`; moves ``cost`` measured are not
    among them): ``run`` still starts on it, and such a move is refused (or fails) when
    reached and the run replanned from there."""
    states = [start, *(from_code(code)[0] for code in planned.expected[:-1])]
    priced = measured_steps(cost, start, planned.moves)
    return plan_problems(list(planned.moves), [d.nsegments for d in states], priced)


def planned_from_plan(
    p: Plan, start: str | Diagram | None = None
) -> tuple[Diagram, PlannedRun, str]:
    """(start state, moves with the codes expected after each, goal code) to run a plan read
    from a plan file (:func:`knotplan.planning.plan.read_plan`); ``start``, when given, must be
    the plan's start."""
    if start is not None:
        given = start if isinstance(start, Diagram) else resolve_state(start)
        if canonical_code(given) != canonical_code(p.start):
            raise RunError(
                f"--from {start} differs from the plan's start {canonical_code(p.start)}"
            )
    planned = _as_run(p)
    goal = planned.expected[-1] if planned.expected else canonical_code(p.start)
    return p.start, planned, goal


def plan_warnings(start: Diagram, planned: PlannedRun, cost: CostModel | None = None) -> list[dict]:
    """:func:`planned_problems` as records ``{step, move, reason}`` (steps counted from 1)."""
    return [
        {"step": i + 1, "move": planned.moves[i], "reason": why}
        for i, why in planned_problems(start, planned, cost)
    ]


def crossings_under_carries(p: Plan) -> int:
    """The crossings already tied when each end is carried over a strand (``C_I+``/``C_T+``
    with v = U), summed: the tie-break among equally cheap executable plans.

    A carried end drags its tail through the crossings it is anchored by, and in the
    simulator that fails more often the more there are, so an over-crossing is best made
    early. Cheaper plans still always win.
    """
    states = [p.start, *(st.state for st in p.steps)]
    return sum(
        before.n
        for before, st in zip(states, p.steps, strict=False)
        if st.move.kind in ("C_I+", "C_T+") and st.move.mark == "U"
    )


def _as_run(p: Plan) -> PlannedRun:
    """A plan's moves and the canonical codes expected after each."""
    return PlannedRun(
        tuple(str(st.move) for st in p.steps), tuple(canonical_code(st.state) for st in p.steps)
    )


def _best_plan(
    start: Diagram,
    goal,
    cost: CostModel,
    max_crossings: int | None,
    kinds: Sequence[str],
    k: int = K_BEST,
    need_feasible: bool = False,
    avoid: frozenset[str] = frozenset(),
    deadline: float | None = None,
) -> Plan:
    """The cheapest of the ``k`` cheapest plans that the simulator can execute.

    A cost model not measured on the arm (Table I) does not know which moves the arm seldom
    makes, so the planner's k best plans are filtered (:func:`feasible`: same target state,
    next-cheapest executable plan; among equally cheap ones the fewest
    :func:`crossings_under_carries`); a measured model prices those moves instead, and only
    the history rule of :func:`~knotplan.sim.primitives.plan_problems` filters. With none
    executable the cheapest plan is returned (or, with ``need_feasible``, NoPlanError). Plans
    whose first move is in ``avoid`` are left out (NoPlanError if that leaves none).
    """
    plans = plan(
        start, goal, cost=arm_costs(cost), moves=tuple(kinds), max_crossings=max_crossings,
        k=k, deadline=deadline,
    )  # fmt: skip
    plans = [p for p in plans if not (p.steps and str(p.steps[0].move) in avoid)]
    if not plans:
        raise NoPlanError(f"every one of the {k} cheapest plans starts with a refused move")
    executable = [p for p in plans if feasible(p, cost)]
    if executable:
        return _fewest_carries(executable)
    if need_feasible:
        raise NoPlanError("none of the cheapest plans is executable")
    return plans[0]


def _fewest_carries(plans: Sequence[Plan]) -> Plan:
    """Of the cheapest of ``plans`` (cheapest first), the one with the fewest
    :func:`crossings_under_carries`; ``min`` keeps the planner's order on ties."""
    cheapest = [p for p in plans if p.total <= plans[0].total + 1e-9]
    return min(cheapest, key=crossings_under_carries)


def _goal_n(goal) -> int:
    return goal.min_crossings if isinstance(goal, KnotGoal) else goal.n


def _is_goal(goal):
    def test(code: str) -> bool:
        if not code:
            return False
        d, _ = from_code(code)
        return bool(goal(d)) if isinstance(goal, KnotGoal) else code == canonical_code(goal)

    return test


def initial_plan(start: Diagram, goal, cost: CostModel) -> PlannedRun:
    """The cheapest plan under the paper's increasing moves (falling back to :data:`SIM_MOVES`)."""
    for kinds, bound in ((INCREASING, None), (SIM_MOVES, None)):
        try:
            return _as_run(_best_plan(start, goal, cost, bound, kinds))
        except NoPlanError:
            continue
    raise RunError(f"no plan from {canonical_code(start)} to the goal with moves {SIM_MOVES}")


def replan(
    code: str,
    goal,
    cost: CostModel,
    avoid: frozenset[str] = frozenset(),
    deadline: float | None = None,
) -> PlannedRun:
    """Cheapest executable plan from a recognised state back to the goal, not starting with
    a move in ``avoid`` (moves refused on the rope as it lies).

    Below the goal's crossing number the paper's increasing moves are tried first.
    The crossing bound is the larger of the recognised and the goal crossing numbers (the
    search with inverse moves grows fast with it); a state more than one crossing above the
    goal is not replanned. Raises :class:`NoPlanError` when no plan is found, and
    :class:`~knotplan.errors.SearchLimitError` when the searches pass ``deadline``
    (a :func:`time.monotonic` value).
    """
    d, _ = from_code(code)
    if d.n > _goal_n(goal) + 1:
        raise NoPlanError(f"recognised state {code} has too many crossings to replan")
    best = functools.partial(_best_plan, avoid=avoid, deadline=deadline)
    if d.n < _goal_n(goal):
        # the paper's increasing moves alone: milliseconds, where inverse moves take minutes
        with contextlib.suppress(NoPlanError):
            return _as_run(best(d, goal, cost, None, INCREASING, need_feasible=True))
    top = max(d.n, _goal_n(goal))
    with contextlib.suppress(NoPlanError):
        return _as_run(best(d, goal, cost, top, SIM_MOVES, k=1, need_feasible=True))
    return _as_run(best(d, goal, cost, top, SIM_MOVES, k=K_BEST))


def retract_first(
    d: Diagram,
    goal,
    cost: CostModel,
    depth: int | None = None,
    avoid: frozenset[str] = frozenset(),
) -> PlannedRun | None:
    """The cheapest executable plan that first retracts an endpoint (``C_I-``/``C_T-``, up to
    ``depth`` times, default as many as ``d`` has crossings, i.e. back to straight if need be)
    and then uses only the paper's increasing moves; None if there is none. Among equally
    cheap plans, the fewest :func:`crossings_under_carries`, as for the first plan. The first
    retract is not one in ``avoid``.

    Not the cheapest plan overall (that needs the inverse-move search), but found in
    milliseconds: the fallback when that search runs out of time. Failed steps typically
    leave a wrong crossing at an end (a kink in the T tail, an end on the wrong side), which a
    few retracts take away (from ``po:1U1L2L2U:-+:1`` the full search can outlive its
    deadline while ``C_T-`` followed by the original plan is there). Some states lead on
    only by retracting every crossing (``po:1U2U3L4L4U3U1L2L:+-+-:1`` needs four), hence the
    default depth.
    """
    best: tuple[float, int, PlannedRun] | None = None
    arm = arm_costs(cost)
    # state code -> (retracts, their codes, segments before each, cost so far, state)
    frontier: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[int, ...], float, Diagram]]
    frontier = {canonical_code(d): ((), (), (), 0.0, d)}
    for _ in range(d.n if depth is None else depth):
        nxt: dict = {}
        for moves, codes, segs, spent, state in frontier.values():
            for step, w in successors(state, ("C_I-", "C_T-"), arm):
                if not moves and str(step.move) in avoid:
                    continue
                code = canonical_code(step.state)
                if code not in nxt or spent + w < nxt[code][3]:
                    nxt[code] = (
                        (*moves, str(step.move)),
                        (*codes, code),
                        (*segs, state.nsegments),
                        spent + w,
                        step.state,
                    )
        for moves, codes, segs, spent, state in nxt.values():
            try:
                plans = plan(state, goal, cost=arm, moves=INCREASING, k=K_BEST)
            except NoPlanError:
                continue
            executable = [
                q
                for q in plans
                if _executable(
                    cost,
                    d,
                    [*moves, *(str(st.move) for st in q.steps)],
                    [*segs, *(b.nsegments for b in [state, *(st.state for st in q.steps)][:-1])],
                )
            ]
            if not executable:
                continue
            chosen = _fewest_carries(executable)
            key = (spent + chosen.total, crossings_under_carries(chosen))
            if best is None or key < best[:2]:
                rest = _as_run(chosen)
                best = (*key, PlannedRun((*moves, *rest.moves), (*codes, *rest.expected)))
        frontier = nxt
    return None if best is None else best[2]


def replan_within(
    code: str, goal, cost: CostModel, seconds: float, avoid: frozenset[str] = frozenset()
) -> PlannedRun | None:
    """:func:`replan` with a deadline ``seconds`` from now; when that finds no plan in time,
    :func:`retract_first` (milliseconds). None if neither has one. Neither plan starts with a
    move in ``avoid``.

    The planner with inverse moves can take minutes on a tangled state; the closed loop
    must not hang on it, nor give up while a few retracts lead back to the paper's moves.
    """
    if not code:
        return None
    with contextlib.suppress(KnotplanError):
        return replan(code, goal, cost, avoid, deadline=time.monotonic() + seconds)
    return retract_first(from_code(code)[0], goal, cost, avoid=avoid)


def _setup(start, goal, knot, costs, planned):
    """(start state, goal, goal planned to, cost model, plan to start on) from :func:`run`'s
    arguments; the goal planned to is :func:`planning_goal`'s."""
    cost = costs if isinstance(costs, CostModel) else load_costs(costs)
    s = start if isinstance(start, Diagram) else resolve_state(start)
    g = resolve_goal(goal, knot)
    if planned is not None:
        return s, g, g, cost, planned
    to, todo = planning_goal(s, g, cost)
    return s, g, to, cost, todo


def planning_goal(start: Diagram, goal, cost: CostModel) -> tuple[object, PlannedRun]:
    """The goal to plan (and replan) to, and the first plan to it.

    A knot type (:class:`~knotplan.planning.search.KnotGoal`) is planned to as such when one of its
    cheapest plans is executable. Otherwise it is planned to the cheapest shipped target of
    that type (``catalog/targets``) that has an executable plan: for ``4_1`` none of the 100
    cheapest plans to any of its states (cost 18-25) is executable (84 kink an inner segment,
    68 carry a kinked end over a strand), while the ``figure-eight`` target has one (cost 30).
    The run still ends on any state of that knot type."""
    first = initial_plan(start, goal, cost)
    if not isinstance(goal, KnotGoal) or not planned_problems(start, first, cost):
        return goal, first
    options = []
    for name in target_names():
        state = load_target(name)
        if goal(state):
            with contextlib.suppress(NoPlanError):
                p = _best_plan(start, state, cost, None, INCREASING, need_feasible=True)
                options.append((p.total, name, state, p))
    if not options:
        return goal, first
    _, _, state, p = min(options, key=lambda o: o[:2])
    return state, _as_run(p)


def _observer(perception: str, start: np.ndarray, seed: int):
    """The loop's perception: a camera observer (sensor noise seeded from ``seed``) or None."""
    if perception == "truth":
        return None
    if perception != "camera":
        raise RunError(f"perception must be 'camera' or 'truth', not {perception!r}")
    from knotplan.sim.perception import CameraObserver

    return CameraObserver(start, rng=np.random.default_rng([seed, 27]), back=PARK)


def run(
    start: str | Diagram | None = None,
    goal: str | Diagram | KnotGoal | None = None,
    *,
    knot: str | None = None,
    seed: int = 0,
    log_path: str | Path | None = None,
    costs: CostModel | str | Path | None = None,
    gui: bool = False,
    max_retries: int = 5,
    planned: PlannedRun | None = None,
    images: bool = True,
    replan_seconds: float = REPLAN_SECONDS,
    stop_after: int | None = None,
    perception: str = "truth",
    rehearse: bool = False,
) -> ExecutionResult:
    """Tie the rope from ``start`` (default straight) to ``goal`` (state) or ``knot`` (type).

    Args:
        start, goal: state names or codes (or Diagrams); ``knot`` a knot type instead of goal.
        seed: seeds the friction and start-pose variation of the simulation.
        log_path: MCAP log to write (None: no log).
        costs: a cost model or the path of a cost TOML (default: the paper's Table I).
        max_retries: failed attempts allowed in total (each followed by a retry or a replan;
            a move refused before the hand moved does not count, see :class:`RunSettings`).
        planned: moves and expected codes to execute first (e.g. from ``knotplan plan --json``);
            default: the planner's cheapest plan.
        replan_seconds: time limit of one replanning search.
        stop_after: end after this many executed moves (see
            :class:`knotplan.sim.execute.RunSettings`).
        perception: ``"truth"`` (default): each state is recognised from the rope's link
            centres; ``"camera"``: from the simulated overhead depth camera with the arm
            parked out of view (``docs/perception.md``). Truth stays the default until the
            camera path meets its recognition targets (``docs/performance.md``).
        rehearse: rehearse each under-crossing's variants on a model of the rope first and
            make the first that comes out there (:mod:`knotplan.sim.rehearse`).

    Returns the :class:`~knotplan.sim.execute.ExecutionResult` (``success`` when the
    recognised final state is the goal).
    """
    s, g, to, cost, todo = _setup(start, goal, knot, costs, planned)

    def replan_fn(code: str, refused: frozenset[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        new = replan_within(code, to, cost, replan_seconds, refused)
        return (new.moves, new.expected) if new is not None else ((), ())

    observe = _observer(perception, start_points(s), seed)
    return execute_moves(
        start_points(s),
        todo,
        recognize_code,
        settings=RunSettings(seed, gui, max_retries, images, stop_after, observe, rehearse),
        replan_fn=replan_fn,
        is_goal=_is_goal(g),
        start_code=canonical_code(s),
        log_path=log_path,
        metadata={
            "costs": {"name": cost.name},
            "goal": g.name if isinstance(g, KnotGoal) else canonical_code(g),
            "planned_to": to.name if isinstance(to, KnotGoal) else canonical_code(to),
            "start_code": canonical_code(s),
        },
    )
