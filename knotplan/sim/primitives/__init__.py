"""Deterministic motion primitives computed from the rope's current point chain.

Every primitive is planned as a :class:`HandPlan` — grasp link, hand waypoints while the
link is held (all in the table frame, TCP heights), release — from the point chain and the
segment geometry of :mod:`knotplan.sim.geometry`, then executed by
:func:`~knotplan.sim.primitives.hand.run_hand_plan`. By motion:

* :mod:`~knotplan.sim.primitives.crossings`: an endpoint carried over a strand, a strand lifted
  over an endpoint (the under-crossing), and the retracts ``C_I-``/``C_T-``;
* :mod:`~knotplan.sim.primitives.kinks`: ``R_I+`` as a self-cross with an end, as a twist of an
  inner segment, or round the rest of the string, and ``R_I-`` of an inner kink (untwist);
* :mod:`~knotplan.sim.primitives.dispatch`: which primitive realises a move
  (:func:`stand_in`), which moves the arm cannot be expected to do (:func:`plan_problems`), and
  :func:`perform_move`;
* :mod:`~knotplan.sim.primitives.hand`: joint paths and the hand motion itself;
* :mod:`~knotplan.sim.primitives.common`: the hand plan, the errors, shared geometry.

The round kink and both twists seldom come out (:func:`weak_reason`); plans the simulator
makes itself avoid them. The result is judged afterwards from the recognised state, never
assumed.
"""

from knotplan.sim.primitives.common import (
    DEFAULT_VARIANT,
    HandPlan,
    MoveRefused,
    PrimitiveError,
    Variant,
)
from knotplan.sim.primitives.dispatch import (
    draw_on_tip,
    has_variants,
    moved_end,
    perform_move,
    plan_is_executable,
    plan_move,
    plan_problems,
    self_crossing_end,
    stand_in,
    supported,
    unfold_tip,
    unsupported_reason,
    weak_reason,
    withdraw_touching_tip,
)
from knotplan.sim.primitives.hand import execute_hand_plan, hand_paths, run_hand_plan

__all__ = [
    "DEFAULT_VARIANT",
    "HandPlan",
    "MoveRefused",
    "PrimitiveError",
    "Variant",
    "draw_on_tip",
    "execute_hand_plan",
    "hand_paths",
    "has_variants",
    "moved_end",
    "perform_move",
    "plan_is_executable",
    "plan_move",
    "plan_problems",
    "run_hand_plan",
    "self_crossing_end",
    "stand_in",
    "supported",
    "unfold_tip",
    "unsupported_reason",
    "weak_reason",
    "withdraw_touching_tip",
]
