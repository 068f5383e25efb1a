"""Camera perception for the closed loop: park the arm out of view, take a depth frame, recognise.

The loop's default perception (``docs/perception.md``): the arm is parked to the side, away
from the fixed overhead camera's view (:data:`VIEW_PARK`), a depth frame is rendered with the
simulated camera and read by :func:`knotplan.geometry.depth.recognize_depth`. One image cannot
tell the I end from the T end; :func:`orient_like` takes the way the chain seen before runs
(every primitive moves at most one end and the rope it carries; the rest stays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knotplan.core.canonical import canonical_code
from knotplan.geometry.capture import Capture
from knotplan.geometry.depth import orient_like, recognize_depth
from knotplan.sim.camera import REALSENSE_D415, DepthCamera, look_down_pose, render_depth
from knotplan.sim.motion import HandPose, MotionError, park
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim

__all__ = ["VIEW_PARK", "CameraObserver", "Perception", "Observation", "observe", "orient_like"]

#: The TCP parked beside the robot (x = 0), out of the overhead camera's view.
VIEW_PARK = HandPose(0.0, 0.35, 0.35, 0.0)


@dataclass(frozen=True)
class Perception:
    """The fixed overhead depth camera of the loop: ``height`` above ``centre``."""

    camera: DepthCamera = REALSENSE_D415
    centre: tuple[float, float] = (0.62, 0.0)  # the view ends at x = 0.165, before the base
    height: float = 0.95  # the whole 0.94 m rope in view wherever the loop lays it

    @property
    def pose(self) -> np.ndarray:
        return look_down_pose(self.centre, self.height)


@dataclass(frozen=True)
class Observation:
    """One capture, what was read from it (chain from I, canonical code) or why not."""

    capture: Capture
    chain: np.ndarray | None
    code: str
    error: str = ""


def observe(
    sim: Sim,
    perception: Perception,
    rng: np.random.Generator | None,
    previous: np.ndarray | None,
    back: HandPose | None = None,
) -> Observation:
    """Park out of view, capture, recognise (I/T as in the ``previous`` chain, if given),
    and park back at ``back`` (if given)."""
    try:
        park(sim, VIEW_PARK)
    except (MotionError, IKError):
        pass  # recognition refuses the frame if the arm is in the way
    sim.settle(0.5)
    cap = render_depth(sim.client, perception.camera, perception.pose, rng)
    if back is not None:
        try:
            park(sim, back)
        except (MotionError, IKError):
            pass
    from knotplan.geometry.recognize import RecognitionError

    try:
        res = recognize_depth(cap.depth, cap.K, cap.pose)
    except RecognitionError as exc:
        return Observation(cap, None, "", str(exc))
    chain, state = orient_like(res, previous)
    return Observation(cap, chain, canonical_code(state))


class CameraObserver:
    """The loop's observation by camera: ``(sim) -> (chain, code)`` with the I/T labelling
    carried from one observation to the next (starting from the known start chain).

    A refused frame gives code ``""`` and no chain (unrecognised, as the link-centre path's
    failures); ``frames`` keeps every observation.
    """

    def __init__(
        self,
        start: np.ndarray,
        perception: Perception = Perception(),
        rng: np.random.Generator | None = None,
        back: HandPose | None = None,
    ):
        self.previous = np.asarray(start, dtype=float).copy()
        self.perception = perception
        self.rng = rng
        self.back = back
        self.frames: list[Observation] = []

    def __call__(self, sim: Sim) -> tuple[np.ndarray | None, str, Capture]:
        ob = observe(sim, self.perception, self.rng, self.previous, self.back)
        self.frames.append(ob)
        if ob.chain is not None:
            self.previous = ob.chain.copy()
        return ob.chain, ob.code, ob.capture
