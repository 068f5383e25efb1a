"""Cost models: Table I exactly, overrides, and errors that name the line."""

from __future__ import annotations

import math

import pytest

from knotplan.errors import CostError
from knotplan.planning.costs import (
    CLASSES,
    KEYS,
    VARIANTS,
    cost_names,
    load_costs,
    parse_costs,
)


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
    with pytest.raises(CostError, match="no cost file .*, nor a shipped cost model named so"):
        load_costs("/nonexistent/costs.toml")


def test_a_refined_key_is_priced_apart_or_as_its_class():
    c = parse_costs('base = "paper-table1"\n[costs]\n"RM_I+(in):inner" = 12\n')
    assert c("RM_I+(in):inner") == 12 and c("RM_I+(in)") == 1
    assert c("RM_I-(in):inner") == c("RM_I-(in)") == 1  # not priced apart: the class's price
    assert c.variants() == {"RM_I+(in):inner": 12} and c.floor("RM_I+(in)") == 1
    cheaper = c.with_costs({"RM_I+(in):inner": 0.5})
    assert cheaper.floor("RM_I+(in)") == 0.5 and cheaper.variants() == {"RM_I+(in):inner": 0.5}
    tail = c.with_costs({"CR+(U,out):tail": 5.0})
    assert tail("CR+(U,out):tail") == 5 and tail("CR+(U,out)") == tail("CR+(U,out):own") == 8
    with pytest.raises(CostError, match="unknown cost class 'CR\\+\\(U,in\\):inner'"):
        parse_costs('base = "paper-table1"\n[costs]\n"CR+(U,in):inner" = 1\n', "f.toml")
    assert set(VARIANTS) <= set(KEYS) and not set(VARIANTS) & set(CLASSES)


def test_measured_keys_are_the_lines_of_a_calibrated_file():
    text = '[costs]\n"RM_I+(in):inner" = 4\n"CR+(L,in)" = "forbidden"\n'
    plain = parse_costs('base = "paper-table1"\n' + text)
    assert plain.measured == ()
    calibrated = parse_costs('base = "paper-table1"\n' + text + "[calibration]\ntrials = 2\n")
    assert calibrated.measured == ("CR+(L,in)", "RM_I+(in):inner")
    assert math.isinf(calibrated("CR+(L,in)"))
    forbidden = calibrated.forbidding(["RM_I+(out):inner"])
    assert forbidden.name == calibrated.name and forbidden.measured == calibrated.measured
    assert math.isinf(forbidden("RM_I+(out):inner")) and forbidden("RM_I+(out)") == 25


def test_a_shipped_model_loads_by_name(tmp_path, monkeypatch):
    assert "paper-table1" in cost_names() and load_costs("paper-table1") == load_costs()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper-table1").write_text('[costs]\n"RM_I+(in)" = 1\n')  # a file wins
    with pytest.raises(CostError, match="no line gives the cost"):
        load_costs("paper-table1")
