"""``knotplan calibrate`` through click's CliRunner: one-line errors, ``--list``, and (slow) a
real 2-trial calibration of one class end to end, then ``plan --costs`` on its output."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from knotplan.cli import main
from knotplan.planning.costs import load_costs
from knotplan.sim.calibrate import MAX_COST, read_results


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--classes", "RM_II-"], "unknown calibration class"),
        (["--seeds", "3..1"], "seeds must be A..B"),
        (["--trials", "5", "--seeds", "0..1"], "need 5 seeds"),
        (["--trials", "2", "--no-files"], "give --results FILE and -o FILE"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, args, message) -> None:
    out = ["--results", str(tmp_path / "r.jsonl"), "-o", str(tmp_path / "c.toml")]
    if "--no-files" in args:
        args, out = args[:-1], []
    res = CliRunner().invoke(main, ["calibrate", *args, *out])
    assert res.exit_code == 1 and message in res.output
    assert "Traceback" not in res.output and len(res.output.strip().splitlines()) == 1


def test_cli_lists_the_classes_and_their_start_states() -> None:
    res = CliRunner().invoke(main, ["calibrate", "--list", "--classes", "CR+(L,in)", "--json"])
    assert res.exit_code == 0, res.output
    (row,) = json.loads(res.output)
    assert row["cost_class"] == "CR+(L,in)" and len(row["starts"]) == 2
    assert row["starts"][0]["expected"] == "po:1U2L3U1L2U3L:---:1"  # the overhand
    text = CliRunner().invoke(main, ["calibrate", "--list"])
    assert text.exit_code == 0 and "po:1U2L3U1L3L2U:-++:2b" in text.output


@pytest.mark.slow
def test_two_trial_calibration_end_to_end(tmp_path) -> None:
    results, out = tmp_path / "r.jsonl", tmp_path / "cal.toml"
    args = ["calibrate", "--classes", "RM_I+(in)", "--trials", "2", "--seeds", "0..1",
            "--results", str(results), "-o", str(out), "--json"]  # fmt: skip
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output)
    assert rec["new_trials"] == 2 and len(read_results(results)) == 2
    cls = rec["classes"]["RM_I+(in)"]
    assert cls["trials"] == 2 and cls["seeds"] == [0, 1]
    assert load_costs(out)("RM_I+(in)") == (1.0 if cls["successes"] else MAX_COST)
    plan = CliRunner().invoke(main, ["plan", "--to", "overhand", "--costs", str(out), "--json"])
    assert plan.exit_code == 0, plan.output
    again = CliRunner().invoke(main, args)  # resumed: every trial is in the file already
    assert again.exit_code == 0 and json.loads(again.output)["new_trials"] == 0
