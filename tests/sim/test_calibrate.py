"""Calibration: start states, Wilson intervals, cost derivation, the resumable results file,
the cost TOML read back by ``load_costs`` (the command: ``tests/cli/test_calibrate_command.py``)."""

from __future__ import annotations

import json
import math
import tomllib

import pytest
from calibrate_fakes import broken_trial, fake_trial
from hypothesis import given
from hypothesis import strategies as st

from knotplan.planning.costs import CLASSES, load_costs
from knotplan.sim.calibrate import (
    CALIBRATION_CLASSES,
    MAX_COST,
    CalibrationError,
    calibrate,
    calibrated_toml,
    derive_costs,
    estimate,
    parse_class_list,
    parse_seeds,
    plan_trials,
    read_results,
    run_calibration,
    wilson,
)
from knotplan.sim.primitives import unsupported_reason


def test_every_start_is_a_move_of_its_class_with_a_primitive() -> None:
    trials = plan_trials(CALIBRATION_CLASSES, 2, range(2))  # raises on a wrong class
    assert len(trials) == 2 * len(CALIBRATION_CLASSES)
    for c in CALIBRATION_CLASSES:
        assert c.cost_class in CLASSES and c.starts
        for s in c.starts:
            n_segments = 2 * s.state.count("U") + 1
            assert unsupported_reason(s.move, n_segments) is None, (c.name, s)


def test_plan_trials_cycles_starts_and_takes_one_seed_each() -> None:
    (cls,) = parse_class_list("CR+(L,in)")
    trials = plan_trials([cls], 3, range(10, 20))
    assert [t.seed for t in trials] == [10, 11, 12]
    assert [t.move for t in trials] == ["C_T+(3,l,L)", "C_I+(5,r,L)", "C_T+(3,l,L)"]
    with pytest.raises(CalibrationError, match="need 3 seeds"):
        plan_trials([cls], 3, range(2))


def test_class_list_and_seed_parsing() -> None:
    names = [c.name for c in parse_class_list("CR+(U,in), RM_I+(in):inner,CR+(U,in)")]
    assert names == ["CR+(U,in)", "RM_I+(in):inner"]
    assert parse_class_list(None) == CALIBRATION_CLASSES
    with pytest.raises(CalibrationError, match="unknown calibration class 'CR\\+\\(X,in\\)'"):
        parse_class_list("CR+(X,in)")
    assert parse_seeds("270..299") == range(270, 300)
    for bad in ("5..2", "a..b", "7", "-1..3"):
        with pytest.raises(CalibrationError):
            parse_seeds(bad)


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),  # the intervals docs/performance.md quotes
    [(10, 10, 72, 100), (5, 10, 24, 76), (7, 16, 23, 67), (0, 16, 0, 19), (3, 16, 7, 43)],
)
def test_wilson_matches_the_documented_intervals(k, n, low, high) -> None:
    lo, hi = wilson(k, n)
    assert (round(100 * lo), round(100 * hi)) == (low, high)


@given(st.integers(1, 200).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_holds_the_rate(kn) -> None:
    k, n = kn
    lo, hi = wilson(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def _records(cls: str, outcomes: list[bool], seconds: float) -> list[dict]:
    (c,) = parse_class_list(cls)
    return [
        {"class": cls, "state": c.starts[0].state, "move": c.starts[0].move, "seed": i,
         "success": ok, "sim_seconds": seconds, "wall_seconds": 1.0}
        for i, ok in enumerate(outcomes)
    ]  # fmt: skip


def _derived():
    recs = (
        _records("RM_I+(in)", [True] * 4, 10.0)  # 10 s to a success: the unit
        + _records("CR+(L,in)", [True, False, True, False], 6.0)  # 12 s: cost 1.2
        + _records("RM_I+(out)", [False] * 4, 8.0)  # never: MAX_COST
        + _records("RM_I+(in):inner", [True, False, False, False], 9.0)  # 36 s: 3.6, no price
    )
    classes = parse_class_list("RM_I+(in),CR+(L,in),RM_I+(out),RM_I+(in):inner")
    return derive_costs(estimate(classes, recs))


def test_cost_is_expected_time_to_a_success_in_units_of_the_cheapest() -> None:
    est, unit = _derived()
    by = {e.name: e for e in est}
    assert unit == pytest.approx(10.0)
    assert by["RM_I+(in)"].cost == pytest.approx(1.0)
    assert by["CR+(L,in)"].cost == pytest.approx(1.2)
    assert by["RM_I+(in):inner"].cost == pytest.approx(3.6)
    lo, hi = wilson(2, 4)
    assert by["CR+(L,in)"].cost_low == pytest.approx(6.0 / hi / 10.0)
    assert by["CR+(L,in)"].cost_high == pytest.approx(6.0 / lo / 10.0)
    never = by["RM_I+(out)"]
    assert never.unmeasurable and never.cost == MAX_COST and math.isinf(never.expected_seconds)
    assert not by["CR+(L,in)"].unmeasurable


def test_nothing_succeeded_gives_no_unit() -> None:
    est, unit = derive_costs(estimate(parse_class_list("RM_I+(out)"), _records(
        "RM_I+(out)", [False, False], 8.0)))  # fmt: skip
    assert unit is None and est[0].cost == MAX_COST and est[0].unmeasurable


def test_cost_toml_round_trips_through_load_costs(tmp_path) -> None:
    est, unit = _derived()
    path = tmp_path / "cal.toml"
    path.write_text(calibrated_toml(est, unit, command="knotplan calibrate ..."), "utf-8")
    model, table1 = load_costs(path), load_costs()
    assert model("RM_I+(in)") == 1.0 and model("CR+(L,in)") == 1.2
    assert model("RM_I+(out)") == MAX_COST
    assert model("CR+(U,out)") == table1("CR+(U,out)")  # not measured: from the base
    assert model("RM_I+(in):inner") == pytest.approx(3.6)  # the twist, priced apart
    assert model.measured == ("RM_I+(in)", "RM_I+(out)", "CR+(L,in)", "RM_I+(in):inner")
    data = tomllib.loads(path.read_text("utf-8"))
    assert set(data["costs"]) == set(model.measured)
    cal = data["calibration"]
    assert cal["command"] == "knotplan calibrate ..." and cal["unit_seconds"] == 10.0
    assert {"knotplan", "pybullet", "numpy", "python"} <= set(cal["versions"])
    inner = cal["classes"]["RM_I+(in):inner"]
    assert (inner["trials"], inner["successes"], inner["seeds"]) == (4, 1, [0, 1, 2, 3])
    assert inner["ci_low"] <= inner["rate"] <= inner["ci_high"]


def test_a_killed_calibration_resumes_from_its_results_file(tmp_path) -> None:
    trials = plan_trials(parse_class_list("CR+(U,out),CR-(L,in)"), 3, range(3))
    path = tmp_path / "r.jsonl"
    first = [fake_trial(t) for t in trials[:2]]
    # two trials done, the third cut off mid-line by the kill
    path.write_text("".join(json.dumps(r) + "\n" for r in first) + '{"class": "CR', "utf-8")
    seen = []
    records = calibrate(trials, path, jobs=2, run_fn=fake_trial, on_result=seen.append)
    assert [r["seed"] for r in records] == [t.seed for t in trials]
    assert records[:2] == first and len(seen) == len(trials)
    stored = read_results(path)
    assert len(stored) == len(trials) and path.read_text("utf-8").endswith("\n")
    again = calibrate(trials, path, jobs=1, run_fn=fake_trial)  # nothing left to run
    assert again == records and len(read_results(path)) == len(trials)


def test_run_calibration_writes_the_cost_model_from_the_named_trials(tmp_path) -> None:
    classes = parse_class_list("CR+(U,out),CR-(L,in)")
    res, out = tmp_path / "r.jsonl", tmp_path / "c.toml"
    extra = fake_trial(plan_trials(parse_class_list("RM_I+(in)"), 1, range(1))[0])
    res.write_text(json.dumps(extra) + "\n", "utf-8")  # another class: kept, not used
    cal = run_calibration(classes, 2, range(2), res, out, command="cmd", run_fn=fake_trial)
    assert cal.new_trials == 4 and len(read_results(res)) == 5
    assert [e.name for e in cal.estimates] == ["CR+(U,out)", "CR-(L,in)"]
    assert all((e.trials, e.successes) == (2, 1) for e in cal.estimates)  # even seeds succeed
    assert set(tomllib.loads(out.read_text("utf-8"))["costs"]) == {"CR+(U,out)", "CR-(L,in)"}
    assert load_costs(out)("CR+(U,out)") == 1.0 and load_costs(out).name == "c"


def test_a_failing_worker_stops_with_the_trial_named(tmp_path) -> None:
    trials = plan_trials(parse_class_list("CR-(L,in)"), 1, range(5, 6))
    with pytest.raises(CalibrationError, match="CR-\\(L,in\\) .* seed 5 failed: RuntimeError"):
        calibrate(trials, tmp_path / "r.jsonl", run_fn=broken_trial)


def test_a_damaged_results_line_is_an_error_naming_it(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('{"class": 1}\n\n', "utf-8")
    with pytest.raises(CalibrationError, match="line 1"):
        read_results(path)
