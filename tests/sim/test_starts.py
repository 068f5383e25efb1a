"""Logged ropes as calibration starts: the shipped ropes, the harvest rule, the file format."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from knotplan.geometry.recognize import recognize_code
from knotplan.io.mcaplog import McapLogger
from knotplan.sim.calibrate import CALIBRATION_CLASSES, logged_rope_points
from knotplan.sim.starts import (
    FORMAT,
    LoggedRope,
    RopeStartError,
    harvest,
    logged_retracts,
    read_rope,
    relaid_code,
    write_rope,
)

KINK_I, KINK_T = "po:1U1L:-:1", "po:1L1U:-:1"  # C_T- / C_I- from them are CR-(L,out)


def test_every_shipped_rope_reads_as_its_start_state() -> None:
    ropes = [(c.name, s) for c in CALIBRATION_CLASSES for s in c.starts if s.rope]
    assert {name for name, _ in ropes} >= {"CR-(L,out)", "CR-(L,in)", "CR-(U,out)", "CR-(U,in)"}
    for name, s in ropes:
        points = logged_rope_points(s.rope, s.state)
        assert points.shape[1] == 3 and len(points) >= 60, (name, s.rope)
        assert recognize_code(points) == s.state, (name, s.rope)


def _log(path: Path, seed: int, start: str, moves: list[tuple[str, str]]) -> Path:
    """A run log: the start code and seed, a rope before every step, the steps
    ``(move, recognised)``; step k's rope is filled with the value k."""
    with McapLogger(path) as lg:
        lg.metadata("knotplan", {"seed": str(seed), "start_code": start})
        lg.rope_points(0.0, -1, np.full((60, 3), -1.0))
        for k, (move, seen) in enumerate(moves):
            pts = np.full((60, 3), float(k))
            lg.step(k + 1.0, step=k, move=move, expected="", recognized=seen, ok=False, points=pts)
            lg.rope_points(k + 1.0, k, pts)
    return path


@pytest.fixture
def logs(tmp_path: Path) -> list[Path]:
    return [
        # seed 1 twice (one seed under two cost tables): one attempt counted
        _log(tmp_path / "a-1.mcap", 1, KINK_I, [("C_T-", KINK_I), ("C_T-", KINK_I)]),
        _log(tmp_path / "b-1.mcap", 1, KINK_I, [("C_T-", KINK_I)]),
        _log(tmp_path / "c-2.mcap", 2, KINK_T, [("C_I-", KINK_T)]),
        # the retract comes second: its state is what the first step left
        _log(tmp_path / "d-3.mcap", 3, "po:::1", [("R_I+(1,l,-,ccw)", KINK_I), ("C_T-", "")]),
    ]


def test_logged_retracts_take_the_rope_and_state_before_each(logs) -> None:
    found = logged_retracts(logs)
    assert [(s.rope.log, s.rope.step, s.move) for s in found] == [
        ("a-1.mcap", 0, "C_T-"), ("a-1.mcap", 1, "C_T-"), ("b-1.mcap", 0, "C_T-"),
        ("c-2.mcap", 0, "C_I-"), ("d-3.mcap", 1, "C_T-"),
    ]  # fmt: skip
    assert {s.key for s in found} == {"CR-(L,out)"}
    last = found[-1].rope
    assert last.state == KINK_I and last.seed == 3 and last.array[0, 0] == 0.0  # step 0's rope
    assert found[0].rope.array[0, 0] == -1.0 and found[0].rope.name == "a-1-step0.json"


def test_a_log_whose_seed_is_not_a_number_is_named(tmp_path: Path) -> None:
    bad = _log(tmp_path / "x.mcap", 0, KINK_I, [("C_T-", KINK_I)])
    with McapLogger(tmp_path / "y.mcap") as lg:
        lg.metadata("knotplan", {"seed": "seven", "start_code": KINK_I})
    with pytest.raises(RopeStartError, match="y.mcap: the log's seed 'seven' is not a number"):
        logged_retracts([bad, tmp_path / "y.mcap"])


def test_harvest_ranks_pairs_by_attempts_once_per_seed(logs) -> None:
    one = harvest(logs, pairs=1, ropes=2)["CR-(L,out)"]
    assert [(s.rope.state, s.move, s.rope.seed) for s in one] == [
        (KINK_I, "C_T-", 1), (KINK_I, "C_T-", 3),
    ]  # fmt: skip
    two = harvest(logs, pairs=2, ropes=1)["CR-(L,out)"]
    assert [(s.rope.state, s.rope.seed) for s in two] == [(KINK_I, 1), (KINK_T, 2)]
    # a rope not accepted is passed over for the next one of its pair, asked only as needed
    asked = []
    picky = harvest(logs, pairs=1, ropes=1, accept=lambda s: asked.append(s) or s.rope.seed > 1)
    assert [s.rope.seed for s in picky["CR-(L,out)"]] == [3]
    assert [s.rope.seed for s in asked] == [1, 3]


def test_harvest_adds_the_retracts_a_replan_asks_for(logs) -> None:
    asked = []

    def asks(state: str, goal: str) -> str | None:
        asked.append(state)
        return "C_I-" if state == KINK_I else "C_T-"  # C_T- at KINK_T is no logged pair

    found = harvest(logs, pairs=1, ropes=2, asks=asks)
    assert asked == [KINK_I]  # the one chosen pair's state, asked once
    assert [(s.move, s.rope.seed) for s in found["CR-(L,out)"]] == [("C_T-", 1), ("C_T-", 3)]
    # C_I- at KINK_I is a Cross over: another key, on every rope logged in that state
    assert [(s.rope.state, s.move, s.rope.seed) for s in found["CR-(U,out)"]] == [
        (KINK_I, "C_I-", 1), (KINK_I, "C_I-", 3),
    ]  # fmt: skip
    assert harvest(logs, pairs=1, asks=lambda state, goal: "C_T-") == harvest(logs, pairs=1)


def test_a_rope_file_round_trips_and_bad_ones_are_refused(tmp_path: Path) -> None:
    rope = LoggedRope(KINK_I, ((0.0, 0.1, 0.2), (0.5, 0.25, 0.125)), "x.mcap", 7, 2)
    path = write_rope(tmp_path / rope.name, rope)
    assert read_rope(path) == rope
    assert json.loads(path.read_text("utf-8"))["points"] == [[0.0, 0.1, 0.2], [0.5, 0.25, 0.125]]
    good = json.loads(path.read_text("utf-8"))
    for change, match in [
        ({"format": "other"}, "not a logged-rope file"),
        ({"points": [[0.0, 1.0]]}, "N x 3"),
        ({"state": "po:1Q"}, "bad logged-rope field"),
        ({"seed": None}, "bad logged-rope field"),
    ]:
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**good, **change}), "utf-8")
        with pytest.raises(RopeStartError, match=match):
            read_rope(bad)
    text = path.read_text("utf-8")
    (tmp_path / "inf.json").write_text(text.replace("0.125", "1e400"), "utf-8")  # parses as inf
    with pytest.raises(RopeStartError, match="finite"):
        read_rope(tmp_path / "inf.json")
    (tmp_path / "nan.json").write_text(text.replace("0.125", "NaN"), "utf-8")
    with pytest.raises(RopeStartError, match="not JSON"):
        read_rope(tmp_path / "nan.json")
    with pytest.raises(RopeStartError, match="No such file"):
        read_rope(tmp_path / "missing.json")
    assert good["format"] == FORMAT


@pytest.mark.slow
def test_every_shipped_rope_reads_as_its_state_laid_out_again() -> None:
    starts = {(s.rope, s.state) for c in CALIBRATION_CLASSES for s in c.starts if s.rope}
    for rope, state in sorted(starts):
        assert relaid_code(logged_rope_points(rope, state), recognize_code, seed=0) == state, rope
