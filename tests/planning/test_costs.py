"""Cost models: Table I exactly, overrides, and errors that name the line."""

from __future__ import annotations

import pytest

from knotplan.errors import CostError
from knotplan.planning.costs import CLASSES, load_costs, parse_costs


def test_default_is_table_one():
    c = load_costs()
    table1 = {
        "RM_I+(in)": 1,
        "RM_I+(out)": 25,
        "CR+(U,in)": 6,
        "CR+(L,in)": 8,
        "CR+(U,out)": 8,
        "CR+(L,out)": 15,
    }
    assert {k: c(k) for k in table1} == table1
    assert set(c.as_dict()) == set(CLASSES)


def test_base_inherits_and_overrides():
    c = parse_costs('base = "paper-table1"\n[costs]\n"RM_III" = 3.5\n')
    assert c("RM_III") == 3.5 and c("CR+(U,in)") == 6


@pytest.mark.parametrize(
    "text, message",
    [
        ('[costs]\n"RM_I+(in)" = 1\n', "no line gives the cost of RM_I+(out)"),
        ('base = "paper-table1"\n[costs]\n"RM_I+(in)" = -1\n', "line 3"),
        ('base = "paper-table1"\n[costs]\n"CR+(X,in)" = 1\n', "unknown cost class"),
        ('base = "paper-table1"\n[costs]\n"RM_III" = "cheap"\n', "must be a number"),
        ('[costs\n"RM_III" = 1\n', "not valid TOML"),
        ("name = 'x'\n", "no [costs] table"),
        ('base = "nope"\n[costs]\n', "no shipped cost model"),
    ],
)
def test_bad_cost_files(text, message):
    with pytest.raises(
        CostError,
        match=message.replace("[", r"\[")
        .replace("(", r"\(")
        .replace(")", r"\)")
        .replace("+", r"\+"),
    ):
        parse_costs(text, "f.toml")


def test_missing_file():
    with pytest.raises(CostError, match="cannot read"):
        load_costs("/nonexistent/costs.toml")
