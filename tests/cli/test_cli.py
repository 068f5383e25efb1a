"""The command line through click's CliRunner: checks 1-3 end to end, JSON shapes, errors."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from knotplan.cli import main

OVERHAND = ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]


def run(*args: str):
    return CliRunner().invoke(main, list(args))


def run_json(*args: str):
    result = run(*args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_check1_through_cli():
    rec = run_json("apply", *OVERHAND[:2])["state"]
    assert rec["face_list"] == "F1(2b,4f) F2(2f,5,3f) F3(1,3b,4b)"


def test_check2_through_cli():
    a = run_json("apply", "R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)")["state"]
    c = run_json("apply", "R_I+(1,l,-,ccw)", "C_T+(2,r,U,cw)")["state"]
    assert a["pdata"] == c["pdata"] and a["face_list"] != c["face_list"]


def test_check3_through_cli():
    rec = run_json("apply", *OVERHAND)["state"]
    assert rec["gauss_word"] == "1 2 3 1 2 3"
    assert rec["pdata"][3] == ["U", "L", "U", "L", "U", "L"]
    assert rec["signs"] == ["-", "-", "-"]
    assert rec["endpoints"]["I"]["outer"] and rec["endpoints"]["T"]["outer"]
    assert rec == run_json("show", "overhand")


def test_show_json_shape_and_code_round_trip():
    rec = run_json("show", "overhand")
    for key in ("code", "crossings", "pdata", "face_list", "surface", "ends"):
        assert key in rec
    assert len(rec["pdata"]) == 5
    assert run_json("show", rec["code"]) == rec
    again = run_json("show", "--pdata", rec["pdata_text"], "--faces", rec["face_list"])
    assert again == rec


def test_show_human_output():
    result = run("show", "overhand")
    assert result.exit_code == 0
    assert "F1(2b,5f) F2(2f,6f,4f) F3(3f,6b) F4(1,4b,7,3b,5b)" in result.output
    assert "po:1U2L3U1L2U3L:---:1" in result.output


def test_sphere_and_unoriented_show():
    rec = run_json("show", "overhand", "--surface", "sphere", "--ends", "unoriented")
    assert rec["code"].startswith("su:") and rec["surface"] == "sphere"


def test_moves_lists_classes_and_costs():
    rec = run_json("moves", "straight")
    by_move = {m["move"]: m for m in rec["moves"]}
    assert by_move["R_I+(1,l,-,ccw)"]["class"] == "RM_I+(in)"
    assert by_move["R_I+(1,l,-,ccw)"]["cost"] == 1
    assert by_move["R_I+(1,l,-,cw)"]["cost"] == 25


def test_plan_through_cli():
    rec = run_json("plan", "--to", "overhand")
    assert rec["total_cost"] == 17
    assert [s["move"] for s in rec["steps"]] == OVERHAND
    assert [s["class"] for s in rec["steps"]] == ["RM_I+(in)", "CR+(U,out)", "CR+(L,in)"]
    assert rec["first_move"] == OVERHAND[0]
    assert rec["steps"][-1]["state"]["code"] == "po:1U2L3U1L2U3L:---:1"


def test_plan_replays_with_apply():
    rec = run_json("plan", "--to", "overhand", "-k", "3")
    for p in rec["plans"]:
        out = run_json("apply", *[s["move"] for s in p["steps"]])
        assert out["state"]["code"] == "po:1U2L3U1L2U3L:---:1"


def test_plan_with_changed_costs(tmp_path):
    f = tmp_path / "costs.toml"
    f.write_text('base = "paper-table1"\n[costs]\n"RM_I+(in)" = 10\n')
    rec = run_json("plan", "--to", "overhand", "--costs", str(f))
    assert rec["total_cost"] == 22


@pytest.mark.parametrize(
    "args, message",
    [
        (["show", "--pdata", "1 2 3; 1 2 1; - - -; U L U; 1 2 1"], "must be even"),
        (["show", "--pdata", "1 2 3 4; 1 1 1 2; - - - -; U L U L; 1 2 1 2"], "passed 3 time"),
        (["show", "--pdata", "1 2; 1 1; - *; U L; 1 2", "--faces", "F1(1)"], "sign must be"),
        (["show", "--pdata", "1 2; 1 1; + -; U L; 3 2", "--faces", "F1(1)"], "has sign"),
        (
            ["show", "--pdata", "1 2; 1 1; - -; U L; 1 2", "--faces", "F1(2f) F2(1,2f,3)"],
            "is not a face",
        ),
        (["show", "--pdata", "1 2; 1 1; - -; U L; 1 2", "--faces", "F1(1)"], "has 1 faces"),
        (
            ["show", "--pdata", "1 2 3 4; 1 2 1 2; + + + +; U U L L; 3 3 4 4", "--faces", "F1(1)"],
            "not planar",
        ),
        (["show", "nosuchknot"], "unknown state name"),
        (["show", "po:1U:-:1"], "passed 1 time"),
        (["apply", "R_I+(1,l)"], "expected"),
        (["apply", "C_T+(2,l,U)"], "segment 2 does not exist"),
        (["apply", "R_I+(1,l,-,ccw)", "C_T+(2,l,U,ccw)"], "does not bound the face"),
        (["apply", "R_I+(1,l,-,ccw)", "R_I-(3)"], "not the loop of a kink"),
        (["apply", "R_I+(1,l,-)"], "needs t"),
        (
            ["plan", "--from", "overhand", "--to", "straight", "--moves", "paper"],
            "only add crossings",
        ),
        (["plan", "--to", "overhand", "--moves", "R_X"], "unknown move kind"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(args, message):
    result = run(*args)
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_bad_cost_file_names_the_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[costs]\n"RM_I+(in)" = 1\n"CR+(U,in)" = -3\n')
    result = run("plan", "--to", "overhand", "--costs", str(f))
    assert result.exit_code != 0 and "line 3" in result.output and "non-negative" in result.output


def test_embed_reports_rope_quality(tmp_path):
    out = str(tmp_path / "o.csv")
    rec = run_json("embed", "figure-eight", "-o", out)
    assert rec["rope_bounds_met"] and rec["clearance_mm"] >= 12 and rec["bend_radius_mm"] >= 15
    plain = run("embed", "figure-eight", "-o", out, "--plain")
    assert plain.exit_code == 0 and "NOT met" in plain.output and "warning:" in plain.output
    assert run("embed", "figure-eight", "-o", out, "--plain", "--rope").exit_code != 0


@pytest.mark.slow  # lays out an 8-crossing shadow twice, about 15 s
def test_embed_max_length(tmp_path):
    """--max-length lets a layout that misses the bounds at 1.0 m grow until they hold."""
    out = str(tmp_path / "o.csv")
    at_one = run("embed", "po:1U2U3U3L2L4U4L1L:--++:7b", "-o", out)
    assert at_one.exit_code == 0 and "warning:" in at_one.output and "--max-length" in at_one.output
    rec = run_json("embed", "po:1U2U3U3L2L4U4L1L:--++:7b", "-o", out, "--max-length", "1.5")
    assert rec["rope_bounds_met"] and 1.0 < rec["length_m"] <= 1.5 and rec["max_length_m"] == 1.5
    assert run_json("recognize", out)["code"] == "po:1U2U3U3L2L4U4L1L:--++:7b"
    for bad in (["--max-length", "nan"], ["--max-length", "0.5"], ["--max-length", "x"]):
        result = run("embed", "overhand", "-o", out, *bad)
        assert result.exit_code != 0 and "Error" in result.output
        assert len(result.output.strip().splitlines()[-1]) < 120
    result = run("embed", "overhand", "-o", out, "--plain", "--max-length", "1.5")
    assert result.exit_code != 0 and "--plain" in result.output


def test_every_command_help_has_an_example() -> None:
    """Each command's --help shows at least one runnable example line."""
    for name in sorted(main.commands):
        result = CliRunner().invoke(main, [name, "--help"])
        assert result.exit_code == 0, name
        assert "Example" in result.output and "knotplan " in result.output, name
