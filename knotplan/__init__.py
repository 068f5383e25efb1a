"""knotplan: knot-state explorer and planner for robot string tying.

Built from Sakuma et al.'s Face List paper: string states as P-data + Face List, shape operations
(Reidemeister moves and Cross of an endpoint), minimum-cost plans, and their execution on a
simulated arm.
"""

__version__ = "0.1.0"
