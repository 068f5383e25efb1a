"""CLI tests of the simulation commands (knotplan.cli.sim): execute and replay, end to end."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from knotplan.cli import main

KINK = "po:1U1L:-:1"


def ONE_STEP(test):  # noqa: N802 - a mark
    """A test of the executed step: in the slow step (a 30 s simulation with the camera), on
    one worker (the fixture runs once, not twice)."""
    return pytest.mark.slow(pytest.mark.xdist_group("one-step-log")(test))


@pytest.fixture(scope="module")
def one_step(tmp_path_factory) -> tuple[object, object]:
    """One executed step (straight -> one kink) read by the depth camera, with its log."""
    d = tmp_path_factory.mktemp("exe")
    log = d / "run.mcap"
    args = ["execute", "--to", KINK, "--log", str(log), "--seed", "1", "--perception", "camera"]
    res = CliRunner().invoke(main, [*args, "--json"])
    return res, log


@ONE_STEP
def test_execute_one_step_json(one_step) -> None:
    res, log = one_step
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["success"] is True and out["log"] == str(log)
    (step,) = out["steps"]
    assert step["move"] == "R_I+(1,l,-,ccw)"
    assert step["expected"] == step["recognized"] == KINK and step["ok"]


@ONE_STEP
def test_replay_re_recognises(one_step, tmp_path) -> None:
    _, log = one_step
    res = CliRunner().invoke(main, ["replay", str(log), "--json", "--frames", str(tmp_path)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["complete"] and out["consistent"] and out["start"] == "po:::1"
    assert [s["rerecognized"] for s in out["steps"]] == [KINK]
    assert [(s["from"], s["links"]) for s in out["steps"]] == [("depth", KINK)]
    assert len(out["frames"]) == 2
    assert (tmp_path / out["frames"][0].split("/")[-1]).read_bytes()[:2] == b"\xff\xd8"
    table = CliRunner().invoke(main, ["replay", str(log)])
    assert table.exit_code == 0 and "R_I+" in table.output


@ONE_STEP
def test_replay_damaged_log_reports_and_fails(one_step, tmp_path) -> None:
    _, log = one_step
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 2000])
    res = CliRunner().invoke(main, ["replay", str(cut)])
    assert res.exit_code == 2
    assert "damaged" in res.output and "Traceback" not in res.output


def test_replay_errors(tmp_path) -> None:
    res = CliRunner().invoke(main, ["replay", str(tmp_path / "missing.mcap")])
    assert res.exit_code == 1 and "no such log file" in res.output
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    res = CliRunner().invoke(main, ["replay", str(junk)])
    assert res.exit_code != 0 and "Traceback" not in res.output


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "exactly one of"),
        (["--to", "overhand", "--knot", "3_1"], "exactly one of"),
        (["--to", "no-such-target"], "unknown state name"),
        (["--knot", "99_9"], ""),
    ],
)
def test_execute_argument_errors(tmp_path, args, message) -> None:
    res = CliRunner().invoke(main, ["execute", *args, "--log", str(tmp_path / "x.mcap")])
    assert res.exit_code == 1, res.output
    assert message in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_execute_bad_plan_files(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    res = CliRunner().invoke(main, ["execute", "--plan", str(bad), "--log", "x.mcap"])
    assert res.exit_code == 1 and "not JSON" in res.output
    bad.write_text(json.dumps({"steps": []}))
    res = CliRunner().invoke(main, ["execute", "--plan", str(bad), "--log", "x.mcap"])
    assert res.exit_code == 1 and "not a plan" in res.output
    plan = CliRunner().invoke(main, ["plan", "--to", "overhand", "--json"])
    good = tmp_path / "plan.json"
    good.write_text(plan.output)
    res = CliRunner().invoke(
        main, ["execute", "--plan", str(good), "--from", KINK, "--log", "x.mcap"]
    )
    assert res.exit_code == 1 and "differs from the plan's start" in res.output
    steps = json.loads(plan.output)["steps"]
    steps[0]["state"]["code"] = "zz"
    bad.write_text(json.dumps({"start": {"code": "po:::1"}, "steps": steps}))
    res = CliRunner().invoke(main, ["execute", "--plan", str(bad), "--log", "x.mcap"])
    assert res.exit_code == 1 and "not a state code: 'zz'" in res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.mark.slow  # over 10 s: the slow step
def test_execute_warns_of_and_refuses_a_move_without_primitive(tmp_path) -> None:
    """A given plan's move that the arm has no motion for is named before the run, refused
    when reached (the rope untouched) and marked so in the table; the run then replans."""
    from knotplan.core.canonical import canonical_code, from_code
    from knotplan.core.moves import apply_move
    from knotplan.core.notation import parse_move as parse_notation

    move = "R_II+(1,l,2,r,U,cw)"  # no Reidemeister II motion
    code = canonical_code(apply_move(from_code(KINK)[0], parse_notation(move)).state)
    plan = tmp_path / "r2.json"
    plan.write_text(
        json.dumps({"start": {"code": KINK}, "steps": [{"move": move, "state": {"code": code}}]})
    )
    log = tmp_path / "r2.mcap"
    res = CliRunner().invoke(
        main,
        ["execute", "--plan", str(plan), "--from", KINK, "--log", str(log), "--max-retries", "0"],
    )
    assert res.exit_code in (0, 1), res.output
    assert f"warning: step 1 {move}: not a move the simulator knows" in res.stderr
    row = next(line for line in res.stdout.splitlines() if line.startswith("│ 1 "))
    assert "refused" in row and KINK in row
    assert f"step 1: MoveRefused: {move} refused" in res.stdout
    assert "Traceback" not in res.output
    # the log keeps why: replay marks the step the same way
    replay = CliRunner().invoke(main, ["replay", str(log)])
    row = next(line for line in replay.stdout.splitlines() if line.startswith("│ 1 "))
    assert "refused" in row and f"step 1: MoveRefused: {move} refused" in replay.stdout
    rows = json.loads(CliRunner().invoke(main, ["replay", str(log), "--json"]).stdout)["steps"]
    assert rows[0]["error"].startswith("MoveRefused") and not rows[0]["ok"]
