"""Cost models: the price of each move class, read from TOML (Table I of the paper by default).

>>> model = load_costs()
>>> model("CR+(U,out)")
8.0
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from knotplan.errors import CostError
from knotplan.planning.shipped import shipped

#: Every cost class a move can have (see ``docs/conventions.md``).
CLASSES: tuple[str, ...] = (
    "RM_I+(in)",
    "RM_I+(out)",
    "CR+(U,in)",
    "CR+(L,in)",
    "CR+(U,out)",
    "CR+(L,out)",
    "RM_I-(in)",
    "RM_I-(out)",
    "CR-(U,in)",
    "CR-(L,in)",
    "CR-(U,out)",
    "CR-(L,out)",
    "RM_II+(U,in)",
    "RM_II+(L,in)",
    "RM_II+(U,out)",
    "RM_II+(L,out)",
    "RM_II-",
    "RM_III",
)

DEFAULT_NAME = "paper-table1"


@dataclass(frozen=True)
class CostModel:
    """A total map from cost class to a non-negative cost; call it with a class name."""

    name: str
    table: tuple[tuple[str, float], ...]

    def __call__(self, cost_class: str) -> float:
        return dict(self.table)[cost_class]

    def as_dict(self) -> dict[str, float]:
        return dict(self.table)

    def with_costs(self, changes: dict[str, float]) -> CostModel:
        """A copy with the classes in ``changes`` repriced."""
        unknown = [c for c in changes if c not in CLASSES]
        if unknown:
            raise CostError(f"unknown cost class {unknown[0]!r}")
        table = dict(self.table)
        table.update(changes)
        return CostModel(f"{self.name}+changes", tuple((c, table[c]) for c in CLASSES))


def _line_of(text: str, key: str) -> int | None:
    pat = re.compile(r'^\s*["\']?' + re.escape(key) + r'["\']?\s*=', re.M)
    m = pat.search(text)
    return text.count("\n", 0, m.start()) + 1 if m else None


def _shipped(name: str) -> str:
    path = shipped("costs", f"{name}.toml")
    if not path.is_file():
        raise CostError(f"no shipped cost model named {name!r}")
    return path.read_text(encoding="utf-8")


def parse_costs(text: str, source: str = "<costs>") -> CostModel:
    """Parse a cost model; errors name the file and the line."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CostError(f"{source}: not valid TOML: {exc}") from None
    costs = data.get("costs")
    if not isinstance(costs, dict):
        raise CostError(f"{source}: no [costs] table")
    base: dict[str, float] = {}
    if "base" in data:
        if data["base"] == source:
            raise CostError(f"{source}: a cost model cannot be its own base")
        base = parse_costs(_shipped(str(data["base"])), str(data["base"])).as_dict()
    table = dict(base)
    for key, value in costs.items():
        line = _line_of(text, key)
        where = f"{source}, line {line}" if line else source
        if key not in CLASSES:
            raise CostError(f"{where}: unknown cost class {key!r}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CostError(f"{where}: cost of {key} must be a number, got {value!r}")
        if value < 0 or value != value:
            raise CostError(f"{where}: cost of {key} must be non-negative, got {value}")
        table[key] = float(value)
    missing = [c for c in CLASSES if c not in table]
    if missing:
        raise CostError(
            f"{source}: no line gives the cost of {missing[0]}"
            + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
            + '; list every class or set base = "paper-table1"'
        )
    return CostModel(str(data.get("name", source)), tuple((c, table[c]) for c in CLASSES))


def load_costs(path: str | Path | None = None) -> CostModel:
    """Load a cost model from a TOML file, or the shipped Table I model when ``path`` is None."""
    if path is None:
        return parse_costs(_shipped(DEFAULT_NAME), DEFAULT_NAME)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CostError(f"cannot read cost file {p}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise CostError(f"cost file {p} is not UTF-8 text") from None
    return parse_costs(text, str(p))
