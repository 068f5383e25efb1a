"""``knotplan costs`` through click's CliRunner: the shipped models, a user's file, errors."""

from __future__ import annotations

import json

from click.testing import CliRunner

from knotplan.cli import main


def _json(*args: str) -> dict:
    res = CliRunner().invoke(main, ["costs", *args, "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_the_calibrated_model_shows_what_was_measured() -> None:
    rec = _json("rv6sl-calibrated")
    rows = {r["key"]: r for r in rec["keys"]}
    assert rec["name"] == "rv6sl-calibrated" and rec["command"].startswith("knotplan calibrate")
    inner = rows["RM_I+(in):inner"]
    assert inner["measured"] and inner["paper_cost"] == 1 and inner["trials"] == 8
    assert inner["ci_low"] <= inner["rate"] <= inner["ci_high"]
    assert not rows["RM_III"]["measured"] and "rate" not in rows["RM_III"]  # from Table I
    table = CliRunner().invoke(main, ["costs", "rv6sl-calibrated"]).output
    assert "RM_I+(in):inner" in table and "8/8 = 100%" in table


def test_a_users_file_forbidden_and_junk_measurements(tmp_path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(
        'base = "paper-table1"\n[costs]\n"RM_III" = "forbidden"\n'
        '[calibration]\ncommand = 3\n[calibration.classes."RM_III"]\nrate = "high"\ntrials = 2\n'
    )
    rec = _json(str(path))
    (row,) = [r for r in rec["keys"] if r["key"] == "RM_III"]
    assert row["cost"] == "forbidden" and row["measured"] and row["trials"] == 2
    assert "rate" not in row and "command" not in rec  # not numbers / not text: left out
    assert _json()["name"] == "paper-table1"


def test_a_missing_model_is_one_line() -> None:
    res = CliRunner().invoke(main, ["costs", "no-such-model"])
    assert res.exit_code == 1 and "shipped cost model" in res.output
    assert len(res.output.strip().splitlines()) == 1
