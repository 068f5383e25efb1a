"""Cost models: the price of each move class, read from TOML (Table I of the paper by default).

A table may also price refined keys (``class:inner``, ``class:own``, ``class:tail``:
:data:`VARIANTS`, computed per move by :func:`knotplan.core.moves.cost_key`) apart from their
class; shipped tables (``catalog/costs``) load by name (:func:`cost_names`).

>>> model = load_costs()
>>> model("CR+(U,out)")
8.0
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from knotplan.core.moves import INNER, OWN, TAIL
from knotplan.errors import CostError
from knotplan.inputs import clip, read_text_bounded
from knotplan.limits import MAX_COST, MAX_COSTS_BYTES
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

#: Refined keys (:func:`knotplan.core.moves.cost_key`) a cost table may price apart from their
#: class; a table that does not prices each as its class.
VARIANTS: tuple[str, ...] = tuple(
    f"{c}:{INNER}" for c in ("RM_I+(in)", "RM_I+(out)", "RM_I-(in)", "RM_I-(out)")
) + tuple(f"CR+({v},{w}):{r}" for r in (OWN, TAIL) for w in ("in", "out") for v in "UL")

#: Every key a ``[costs]`` table may set.
KEYS: tuple[str, ...] = CLASSES + VARIANTS

DEFAULT_NAME = "paper-table1"

#: The word a cost table uses for a move that must never be made (its cost is ``math.inf``).
FORBIDDEN = "forbidden"


@dataclass(frozen=True)
class CostModel:
    """A total map from cost class to a non-negative cost, with optional prices for refined
    keys (:data:`VARIANTS`); call it with a class or a refined key.

    A forbidden key costs ``math.inf``; searches never take such a move. ``measured`` lists
    the keys whose price a calibration measured (the ``[costs]`` lines of a file with a
    ``[calibration]`` table).

    >>> model = load_costs().with_costs({"RM_I+(in):inner": 9.0})
    >>> model("RM_I+(in):inner"), model("RM_I+(out):inner"), model.floor("RM_I+(in)")
    (9.0, 25.0, 1.0)
    """

    name: str
    table: tuple[tuple[str, float], ...]
    measured: tuple[str, ...] = ()

    @cached_property
    def _prices(self) -> dict[str, float]:
        return dict(self.table)

    def __call__(self, key: str) -> float:
        prices = self._prices
        return prices[key] if key in prices else prices[key.partition(":")[0]]

    def as_dict(self) -> dict[str, float]:
        return dict(self.table)

    def variants(self) -> dict[str, float]:
        """The refined keys this model prices apart from their class."""
        return {k: c for k, c in self.table if k in VARIANTS}

    def floor(self, cost_class: str) -> float:
        """The least price of the class and its refined keys (a search's lower bound)."""
        prefix = cost_class + ":"
        return min(c for k, c in self.table if k == cost_class or k.startswith(prefix))

    def forbidding(self, keys: Iterable[str]) -> CostModel:
        """The same model (same name) with ``keys`` forbidden: moves nothing can make."""
        return CostModel(
            self.name, _ordered({**self._prices, **dict.fromkeys(keys, math.inf)}), self.measured
        )

    def with_costs(self, changes: dict[str, float]) -> CostModel:
        """A copy with the keys in ``changes`` repriced."""
        unknown = [c for c in changes if c not in KEYS]
        if unknown:
            raise CostError(f"unknown cost class {unknown[0]!r}")
        table = dict(self.table)
        table.update(changes)
        return CostModel(f"{self.name}+changes", _ordered(table), self.measured)


def _ordered(table: dict[str, float]) -> tuple[tuple[str, float], ...]:
    return tuple((k, table[k]) for k in KEYS if k in table)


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
    except RecursionError:
        raise CostError(f"{source}: TOML nested too deeply") from None
    costs = data.get("costs")
    if not isinstance(costs, dict):
        raise CostError(f"{source}: no [costs] table")
    base = CostModel("", ())
    if "base" in data:
        if data["base"] == source:
            raise CostError(f"{source}: a cost model cannot be its own base")
        base = parse_costs(_shipped(str(data["base"])), str(data["base"]))
    table = base.as_dict()
    for key, value in costs.items():
        line = _line_of(text, key)
        where = f"{source}, line {line}" if line else source
        if key not in KEYS:
            raise CostError(f"{where}: unknown cost class {key!r}")
        table[key] = _cost_value(value, f"{where}: cost of {key}")
    missing = [c for c in CLASSES if c not in table]
    if missing:
        raise CostError(
            f"{source}: no line gives the cost of {missing[0]}"
            + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
            + '; list every class or set base = "paper-table1"'
        )
    measured = set(base.measured) | (set(costs) if "calibration" in data else set())
    return CostModel(
        str(data.get("name", source)), _ordered(table), tuple(k for k in KEYS if k in measured)
    )


def _cost_value(value: object, what: str) -> float:
    """A finite cost in [0, MAX_COST], or ``math.inf`` for the word ``forbidden``."""
    if value == FORBIDDEN:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CostError(f"{what} must be a number or {FORBIDDEN!r}, got {clip(value)!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise CostError(
            f"{what} must be finite, got {value} (write {FORBIDDEN!r} for an impossible move)"
        )
    if value < 0:
        raise CostError(f"{what} must be non-negative, got {clip(value)}")
    if value > MAX_COST:
        raise CostError(f"{what} must be at most {MAX_COST:g}, got {clip(value)}")
    return float(value)


def cost_json(cost: float) -> float | str:
    """A cost as JSON: the number, or ``"forbidden"`` for an impossible move."""
    return FORBIDDEN if math.isinf(cost) else cost


def cost_names() -> list[str]:
    """Names of the shipped cost models (``catalog/costs``), sorted."""
    return sorted(p.name[:-5] for p in shipped("costs").iterdir() if p.name.endswith(".toml"))


def _text_of(path: str | Path | None) -> tuple[str, str]:
    """(TOML text, source name) of a cost file, a shipped model's name, or Table I (None)."""
    if path is None:
        return _shipped(DEFAULT_NAME), DEFAULT_NAME
    p = Path(path)
    if not p.exists() and str(path) in cost_names():
        return _shipped(str(path)), str(path)
    try:
        return read_text_bounded(p, MAX_COSTS_BYTES, "cost file"), str(p)
    except FileNotFoundError:
        names = ", ".join(cost_names())
        raise CostError(f"no cost file {p}, nor a shipped cost model named so ({names})") from None
    except OSError as exc:
        raise CostError(f"cannot read cost file {p}: {exc.strerror}") from None


def load_costs(path: str | Path | None = None) -> CostModel:
    """Load a cost model from a TOML file, or the shipped model of that name (no such file,
    no suffix: ``rv6sl-calibrated``), or the shipped Table I model when ``path`` is None."""
    return parse_costs(*_text_of(path))


#: What :func:`cost_report` keeps of a key's ``[calibration.classes]`` record (numbers only).
MEASUREMENT_FIELDS = ("successes", "trials", "rate", "ci_low", "ci_high", "cost_low", "cost_high")


def cost_report(path: str | Path | None = None) -> dict:
    """A cost model as a record (``knotplan costs``): its name, the calibration command and
    date when it has them, and per key its cost, Table I's, and what was measured.

    >>> row = cost_report("rv6sl-calibrated")["keys"][0]
    >>> row["key"], row["measured"], row["trials"], row["paper_cost"]
    ('RM_I+(in)', True, 8, 1.0)
    """
    text, source = _text_of(path)
    model = parse_costs(text, source)
    table1 = load_costs()
    cal = tomllib.loads(text).get("calibration")
    cal = cal if isinstance(cal, dict) else {}
    classes = cal.get("classes") if isinstance(cal.get("classes"), dict) else {}
    rows = []
    for key, cost in model.table:
        got = classes.get(key) if isinstance(classes.get(key), dict) else {}
        rows.append(
            {
                "key": key,
                "cost": cost_json(cost),
                "paper_cost": cost_json(table1(key)),
                "measured": key in model.measured,
                **{f: got[f] for f in MEASUREMENT_FIELDS if _number(got.get(f))},
            }
        )
    about = {k: clip(cal[k], 300) for k in ("command", "date") if isinstance(cal.get(k), str)}
    return {"name": model.name, "source": source, **about, "keys": rows}


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
