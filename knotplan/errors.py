"""Named exceptions: every user-facing failure is one of these, with a one-line message."""


class KnotplanError(Exception):
    """Base class: a domain error the CLI turns into a one-line message and exit status 1."""


class DiagramError(KnotplanError):
    """Data that is not a valid planar string diagram."""


class NotationError(KnotplanError):
    """Text in the paper's notation (P-data, Face List, move, code) that cannot be parsed."""


class MoveError(KnotplanError):
    """A move that does not apply to the given state; the message says why."""


class NoPlanError(KnotplanError):
    """No plan reaches the target under the chosen moves and bound."""


class SearchLimitError(NoPlanError):
    """A search that ran out of its deadline or expansion budget before it found a plan."""


class CostError(KnotplanError):
    """A malformed cost model."""


class CatalogueError(KnotplanError):
    """A catalogue file that is missing, damaged or not a knotplan catalogue."""
