"""Ropes for the simulation tests: recorded link centres and embedded start states."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "sim" / "data"


def recorded(name: str) -> np.ndarray:
    """The link centres recorded in ``tests/sim/data/<name>`` (the chain a run plans on)."""
    return np.array(json.loads((DATA / name).read_text())["points"])


def embedded(code: str) -> np.ndarray:
    """The start points of the state with canonical ``code``, as a run lays it out."""
    from knotplan.core.canonical import from_code
    from knotplan.sim.run import start_points

    return start_points(from_code(code)[0])


def arm_world(client: int):
    """Table, arm and a straight rope of 8 links, as long as the default 60: for tests of the
    arm alone (the hand kept off the rope), at a twentieth of the physics time per step."""
    from knotplan.sim.execute import straight_rope
    from knotplan.sim.rope import RopeParams
    from knotplan.sim.world import SimConfig, create_world

    coarse = RopeParams(n_links=8, pitch=RopeParams().length / 8)
    return create_world(client, straight_rope(coarse), SimConfig(rope=coarse))
