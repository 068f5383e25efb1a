"""Plans as values, and the plan file format (the output of ``knotplan plan --json``).

A plan file is JSON: ``start`` (a state record of :func:`~knotplan.core.describe.describe`),
``steps`` (each with ``move``, ``class``, ``cost``, running ``total`` and the resulting
``state``), ``total_cost`` and ``first_move``. :meth:`Plan.to_dict` writes it and
:meth:`Plan.from_dict` reads it back, re-applying every move to the model so that a plan whose
recorded states disagree with its moves is refused rather than executed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from knotplan.core.canonical import canonical_code, from_code
from knotplan.core.describe import describe
from knotplan.core.diagram import Diagram
from knotplan.core.moves import Move, apply_move
from knotplan.core.notation import parse_move
from knotplan.errors import KnotplanError
from knotplan.inputs import InputLimitError, load_json_bounded, read_text_bounded
from knotplan.limits import MAX_INPUT_BYTES, MAX_PLAN_STEPS


class PlanFileError(KnotplanError):
    """A plan file that is not JSON, not a knotplan plan, or whose steps do not follow."""


@dataclass(frozen=True)
class PlanStep:
    """One operation of a plan and the state it produces."""

    move: Move
    cost_class: str
    cost: float
    state: Diagram


@dataclass(frozen=True)
class Plan:
    """A sequence of operations from ``start``; ``first_move`` is what the robot executes next."""

    start: Diagram
    steps: tuple[PlanStep, ...]
    total: float

    @property
    def first_move(self) -> Move | None:
        return self.steps[0].move if self.steps else None

    @property
    def end(self) -> Diagram:
        return self.steps[-1].state if self.steps else self.start

    def to_dict(self, ends: str = "oriented") -> dict[str, Any]:
        """The plan file record (also ``knotplan plan --json``)."""
        running = 0.0
        steps = []
        for s in self.steps:
            running += s.cost
            steps.append(
                {
                    "move": str(s.move),
                    "class": s.cost_class,
                    "cost": s.cost,
                    "total": running,
                    "state": describe(s.state, ends),
                }
            )
        return {
            "start": describe(self.start, ends),
            "total_cost": self.total,
            "steps": steps,
            "first_move": str(self.first_move) if self.first_move else None,
        }

    @classmethod
    def from_dict(cls, rec: Any) -> Plan:
        """The plan of a plan file record; raises :class:`PlanFileError` on anything else.

        Costs are taken from the record; moves are re-applied from the start and each result
        must be the recorded state (compared as canonical codes).
        """
        try:
            start_code = str(rec["start"]["code"])
            raw = [
                (str(s["move"]), str(s["state"]["code"]), s.get("cost", 0.0)) for s in rec["steps"]
            ]
        except (KeyError, TypeError, AttributeError) as exc:
            raise PlanFileError(f"not a plan from 'knotplan plan --json' (missing {exc})") from None
        if len(raw) > MAX_PLAN_STEPS:
            raise PlanFileError(f"plan has {len(raw):,} steps, more than {MAX_PLAN_STEPS:,}")
        try:
            start, _ = from_code(start_code)
        except KnotplanError as exc:
            raise PlanFileError(f"start: {exc}") from None
        steps, state = [], start
        for i, (text, code, cost) in enumerate(raw, 1):
            try:
                step = _checked_step(state, text, code, cost)
            except KnotplanError as exc:
                raise PlanFileError(f"step {i}: {exc}") from None
            steps.append(step)
            state = step.state
        return cls(start, tuple(steps), sum(s.cost for s in steps))


def _checked_step(state: Diagram, text: str, code: str, cost: Any) -> PlanStep:
    """The step ``text`` from ``state``, which must give the state of ``code``."""
    step = apply_move(state, parse_move(text))
    if canonical_code(step.state) != canonical_code(from_code(code)[0]):
        raise PlanFileError(f"{text} does not give the recorded state {code}")
    if not isinstance(cost, (int, float)) or isinstance(cost, bool) or not 0 <= cost < 1e12:
        raise PlanFileError(f"cost {cost!r} is not a finite number >= 0")
    return PlanStep(step.move, step.cost_class, float(cost), step.state)


def read_plan(path: str | Path) -> Plan:
    """The plan in a plan file (``knotplan plan --json > PLAN.json``)."""
    try:
        text = read_text_bounded(path, MAX_INPUT_BYTES, "plan file")
    except InputLimitError as exc:
        raise PlanFileError(str(exc)) from None
    rec = load_json_bounded(text, str(path), PlanFileError)
    try:
        return Plan.from_dict(rec)
    except PlanFileError as exc:
        raise PlanFileError(f"{path}: {exc}") from None
