"""Rehearsing a move on a model of the rope before the arm makes it.

A primitive's motion is computed from the rope's geometry, and for the under-crossing that
geometry does not decide the outcome: the same lift comes out on one rope and leaves the
next unchanged, but on one rope it mostly comes out (or not) whatever the friction
(``docs/simulation.md``). So before an under-crossing the loop can try its ranked variants
(:class:`~knotplan.sim.primitives.Variant`) on models: fresh physics worlds with the rope
laid along the link centres the arm plans from and the arm where it is, one with nominal
friction and one varied. The first variant that gives the expected state on every model is
made on the real rope; if none does, the primitive's own motion is. The models are the
simulator's own rope model, so on this simulated cell they differ from the rope they stand
for only in friction, the seeded start offsets and what the rope's history left in it (its
rest shape, its motion); on a real cell a rehearsal is worth what the rope model is worth.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from knotplan.sim.gripper import GraspError
from knotplan.sim.motion import MotionError
from knotplan.sim.primitives import PrimitiveError, Variant, perform_move
from knotplan.sim.rope import rope_chain
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim, connect, create_world

__all__ = ["MODELS", "VARIANTS", "Rehearsal", "rehearse"]

#: The variants rehearsed, in order: the primitive's own motion, then the next four
#: placements (lift and lay points at least 1 cm apart).
VARIANTS: tuple[Variant, ...] = tuple(Variant(rank) for rank in range(5))
#: Models a variant must come out on: the nominal rope, then varied ones (a variant that
#: comes out only for one friction is not counted on).
MODELS = 2
#: Seeds the models' variation (fixed: a rehearsal is deterministic).
MODEL_SEED = 28


@dataclass(frozen=True)
class Rehearsal:
    """The variant to make (None: no rehearsal gave the expected state) and what each
    variant tried gave in the model: its state code, or the error that stopped it."""

    variant: Variant | None
    tried: tuple[tuple[Variant, str], ...]

    def summary(self) -> str:
        """One line for the run's log."""
        parts = [f"{v}: {out or 'unreadable'}" for v, out in self.tried]
        chosen = f"making {self.variant}" if self.variant else "none came out, making placement 1"
        return f"rehearsed {len(self.tried)}: " + "; ".join(parts) + f" -> {chosen}"


def rehearse(
    points: np.ndarray,
    q: np.ndarray,
    move: str,
    later: Sequence[str],
    expected: str,
    recognize_fn: Callable[[np.ndarray], str],
    variants: Sequence[Variant] = VARIANTS,
    *,
    models: int = MODELS,
    deadline: float | None = None,
) -> Rehearsal:
    """Rehearse ``move`` (with the plan's ``later`` moves, as :func:`perform_move` takes them)
    on model ropes along the link centres ``points`` with the arm at joints ``q``, one variant
    after another until one gives ``expected`` (as ``recognize_fn`` reads the model's rope) on
    each of ``models`` models: the nominal one, then ones whose friction and pose are varied
    as the simulated cell's seeds vary them (a variant stops at its first model that fails).
    ``deadline`` (:func:`time.monotonic` seconds): no variant is started after it."""
    if models < 1:
        raise ValueError(f"a rehearsal needs at least one model, not {models}")
    tried: list[tuple[Variant, str]] = []
    for v in variants:
        if deadline is not None and time.monotonic() > deadline:
            break
        out = expected
        for k in range(models):
            out = _rehearse_one(points, q, move, later, v, recognize_fn, k)
            if out != expected:
                break
        tried.append((v, out))
        if out == expected:
            return Rehearsal(v, tuple(tried))
    return Rehearsal(None, tuple(tried))


def _rehearse_one(points, q, move, later, variant: Variant, recognize_fn, k: int) -> str:
    """The state code ``variant`` of ``move`` gives on model ``k`` (0: nominal), or why it
    stopped."""
    client = connect()
    try:
        rng = np.random.default_rng([MODEL_SEED, k]) if k else None
        model = create_world(client, points, rng=rng)
        _place_arm(model, q)
        model.settle(1.0)
        perform_move(model, move, later, variant=variant)
        try:
            return str(recognize_fn(rope_chain(model.rope)))
        except Exception:  # noqa: BLE001 - any recogniser failure is an unreadable rope
            return ""
    except (PrimitiveError, GraspError, IKError, MotionError) as exc:
        return f"{type(exc).__name__}: {exc}"
    finally:
        p.disconnect(client)


def _place_arm(sim: Sim, q: np.ndarray) -> None:
    """Put the model's arm at joints ``q`` (at rest) and hold it there."""
    for j, qj in zip(sim.arm.joints, q, strict=True):
        p.resetJointState(sim.arm.body, j, float(qj), physicsClientId=sim.client)
    sim.command(np.asarray(q, dtype=float))
