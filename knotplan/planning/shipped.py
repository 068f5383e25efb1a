"""Where the data shipped in ``catalog/`` lives (named targets, cost tables).

Installed, it is the package ``knotplan.catalog``; run from a source checkout (``python -m
knotplan.cli`` in the repository root imports the source tree), it is the checkout's
``catalog/`` folder beside the package.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable
from pathlib import Path


def shipped(*parts: str) -> Traversable:
    """The shipped file or folder ``catalog/<parts...>``."""
    try:
        root: Traversable = resources.files("knotplan.catalog")
    except ModuleNotFoundError:
        root = Path(__file__).resolve().parents[2] / "catalog"
    for part in parts:
        root = root / part
    return root
