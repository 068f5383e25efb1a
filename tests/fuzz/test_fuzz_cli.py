"""Property-based fuzzing of every command's inputs against the contract of issue 26.

Each property runs twice: a few examples in the default suite, many under ``-m slow``. The
contract (``cli_contract.check_contract``): exit 0 with valid (strict JSON) output, or a
non-zero exit with one line on stderr and no traceback; watched files unchanged on failure.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_contract import check_contract
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import Writer

from knotplan.core.notation import format_code, pdata_text
from knotplan.planning.costs import CLASSES

from strategies import states

FAST, SLOW = 12, 300
_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}

# -- strategies --------------------------------------------------------------------------------
ODD_NUMBERS = ["²", "٣", "１", "0", "-1", "+1", " 1", "1.0", "1e3", "1" * 4_400, "9" * 20, ""]
numbers = st.one_of(
    st.integers(0, 40).map(str),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(ODD_NUMBERS),
)
noise = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=30)
tokens = st.one_of(numbers, st.sampled_from(list("lrUL+-fb,;()") + ["cw", "ccw"]), noise)


SLOTS = {
    "k": numbers, "a": numbers, "b": numbers, "c": numbers, "s": st.sampled_from("+-"),
    "d": st.sampled_from("lr"), "da": st.sampled_from("lr"), "db": st.sampled_from("lr"),
    "v": st.sampled_from("UL"), "t": st.sampled_from(["cw", "ccw"]),
}  # fmt: skip
ARITY = {
    "R_I+": "k d s t", "C_I+": "k d v t", "C_T+": "k d v t", "R_I-": "k", "C_I-": "",
    "C_T-": "", "R_II+": "a da b db v t", "R_II-": "a b", "R_III": "a b c",
}  # fmt: skip


@st.composite
def move_texts(draw):
    """Moves shaped by the grammar (odd numbers in the number slots), or loose token soup."""
    kind = draw(st.sampled_from(sorted(ARITY)))
    slots = ARITY[kind].split()
    args = [
        draw(SLOTS[x] | tokens) if draw(st.integers(0, 5)) == 0 else draw(SLOTS[x]) for x in slots
    ]
    loose = draw(st.lists(tokens, max_size=7))
    shaped = f"{kind}({','.join(args)})" if args else kind
    return draw(st.sampled_from([shaped, shaped, shaped, f"{kind}({','.join(loose)})"]))


def mutate(text: str):
    """``text`` with one slice replaced by fuzz."""
    return st.tuples(st.integers(0, len(text)), st.integers(0, 4), tokens).map(
        lambda t: text[: t[0]] + t[2] + text[t[0] + t[1] :]
    )


valid_codes = states(max_steps=4, max_crossings=4).map(format_code)
codes = st.one_of(valid_codes, valid_codes.flatmap(mutate), noise, st.lists(tokens).map("".join))
pdatas = st.one_of(
    states(max_steps=3, max_crossings=3).map(pdata_text).flatmap(mutate),
    st.lists(st.lists(tokens, max_size=6).map(" ".join), max_size=6).map("; ".join),
)
faces = st.lists(
    st.tuples(
        numbers, st.lists(st.tuples(numbers, st.sampled_from(["", "f", "b", "x"])), max_size=4)
    ),
    max_size=4,
).map(lambda fs: " ".join(f"F{n}({','.join(a + b for a, b in es)})" for n, es in fs))
json_values = st.recursive(
    st.one_of(
        st.none(), st.booleans(), st.floats(), st.integers(-(10**400), 10**400), noise,
    ),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(noise, kids, max_size=4),
    max_leaves=30,
)  # fmt: skip


def _tmp() -> Path:
    return Path(tempfile.mkdtemp(prefix="knotplan-fuzz-"))


def pair(prop, **strategies):
    """The default-suite and slow versions of one property."""
    fast = settings(max_examples=FAST, **_COMMON)(given(**strategies)(prop))
    slow = settings(max_examples=SLOW, **_COMMON)(given(**strategies)(prop))
    return fast, pytest.mark.slow(slow)


# -- properties --------------------------------------------------------------------------------
def _state_commands(code, move, pdata, face_list):
    check_contract(["show", code, "--json"])
    check_contract(["apply", "--from", code, move, "--json"])
    check_contract(["apply", move, move])
    check_contract(["moves", code, "--limit", "5", "--json"])
    check_contract(["show", "--pdata", pdata, "--faces", face_list, "--json"])
    check_contract(["show", "--pdata", pdata, "--surface", "sphere"])


test_state_commands, test_state_commands_slow = pair(
    _state_commands, code=codes, move=move_texts(), pdata=pdatas, face_list=faces
)


def _plan(start, target, knot, bound):
    args = ["plan", "--from", start, "--timeout", "0.5", "--json", "--max-crossings", bound]
    check_contract([*args, "--to", target])
    check_contract([*args[:-2], "--knot", knot])


test_plan, test_plan_slow = pair(
    _plan,
    start=codes,
    target=codes,
    knot=st.one_of(st.sampled_from(["3_1", "m3_1", "4_1", "0_1", "3_1#m3_1"]), noise),
    bound=st.integers(-1, 13).map(str),
)


def _costs(table, extra):
    folder = _tmp()
    f = folder / "c.toml"
    lines = [f'"{k}" = {v}' for k, v in table.items()] + [extra]
    f.write_text('base = "paper-table1"\n[costs]\n' + "\n".join(lines) + "\n", encoding="utf-8")
    check_contract(["moves", "overhand", "--costs", f, "--json"], [f])
    check_contract(["plan", "--to", "overhand", "--costs", f, "--timeout", "0.5", "--json"], [f])


cost_values = st.one_of(
    st.floats().map(lambda x: repr(x).replace("nan", "nan").replace("inf", "inf")),
    st.integers(-(10**450), 10**450).map(str),
    st.sampled_from(['"forbidden"', '"cheap"', "true", "[1]", "{a = 1}", "1e999", "-0.0"]),
)
test_costs, test_costs_slow = pair(
    _costs,
    table=st.dictionaries(st.sampled_from([*CLASSES, "RM_X"]), cost_values, max_size=4),
    extra=st.sampled_from(["", "x = " + "[" * 600 + "]" * 600, "[[costs]]", "name = 3"]),
)


def _write_chain(folder: Path, kind: str, payload) -> Path:
    if kind == "json":
        f = folder / "c.json"
        f.write_text(json.dumps(payload), encoding="utf-8")
    elif kind == "csv":
        f = folder / "c.csv"
        rows = payload if isinstance(payload, list) else [payload]
        f.write_text("\n".join(",".join(map(str, r if isinstance(r, list) else [r])) for r in rows))
    else:
        f = folder / "c.npy"
        arr = np.asarray(np.random.default_rng(len(str(payload))).random((5, 3)))
        np.save(f, arr)
        raw = bytearray(f.read_bytes())
        pos = len(str(payload)) % len(raw)
        raw[pos : pos + 4] = str(payload).encode()[:4]
        f.write_bytes(bytes(raw))
    return f


def _recognize(kind, payload, tol):
    f = _write_chain(_tmp(), kind, payload)
    check_contract(["recognize", f, "--json", *(["--tol", tol] if tol else [])], [f])


chains = st.one_of(
    json_values,
    st.lists(st.lists(st.floats(-1, 1), min_size=3, max_size=3), min_size=0, max_size=40),
    st.lists(st.lists(st.floats(), max_size=4), max_size=10),
)
test_recognize, test_recognize_slow = pair(
    _recognize,
    kind=st.sampled_from(["json", "csv", "npy"]),
    payload=chains,
    tol=st.one_of(st.none(), st.sampled_from(["0", "-1", "nan", "inf", "1e-3", "x"])),
)


def _execute_plan(payload):
    """A plan file of any shape; the log path is a folder, so a valid plan fails one line."""
    folder = _tmp()
    f = folder / "p.json"
    f.write_text(payload if isinstance(payload, str) else json.dumps(payload), encoding="utf-8")
    check_contract(["execute", "--plan", f, "--log", folder, "--json"], [f])


good_plan = json.dumps({"start": {"code": "po:::1"}, "steps": [], "total_cost": 0})
test_execute_plan, test_execute_plan_slow = pair(
    _execute_plan, payload=st.one_of(json_values, mutate(good_plan), st.just(good_plan))
)


def _replay(messages, cut):
    folder = _tmp()
    f = folder / "run.mcap"
    with open(f, "wb") as stream:
        w = Writer(stream)
        w.start("knotplan", "")
        w.add_metadata("knotplan", {"plan": "[]"})
        sid = w.register_schema("x", "jsonschema", b"{}")
        chans = {
            t: w.register_channel(t, "json", sid)
            for t in ("/steps", "/rope_points", "/camera", "/log")
        }
        for i, (topic, body) in enumerate(messages):
            data = (
                body.encode("utf-8", "surrogatepass")
                if isinstance(body, str)
                else json.dumps(body).encode()
            )
            w.add_message(chans[topic], i, data, i)
        w.finish()
    if cut:
        f.write_bytes(f.read_bytes()[: max(8, len(f.read_bytes()) - cut)])
    check_contract(["replay", f, "--json", "--frames", folder / "frames"], [f])


test_replay, test_replay_slow = pair(
    _replay,
    messages=st.lists(
        st.tuples(
            st.sampled_from(["/steps", "/rope_points", "/camera", "/log"]), json_values | noise
        ),
        max_size=5,
    ),
    cut=st.integers(0, 300),
)


@pytest.fixture(scope="module")
def catalogue(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cat") / "c.sqlite"
    check_contract(["build", "--max-crossings", "2", "--catalog", path])
    return path


@settings(max_examples=FAST, **_COMMON)
@given(
    crossings=st.integers(-(10**20), 10**20).map(str) | numbers,
    knot=noise | st.sampled_from(["3_1", "m3_1", "0_1"]),
    limit=numbers,
    fmt=st.sampled_from(["json", "csv", "graphml", "xml"]),
)
def test_catalogue_commands(catalogue, crossings, knot, limit, fmt):
    check_contract(
        ["query", "--catalog", catalogue, "--crossings", crossings, "--json"], [catalogue]
    )
    check_contract(["query", "--catalog", catalogue, "--knot", knot, "--limit", limit], [catalogue])
    check_contract(["stats", "--catalog", catalogue, "--json"], [catalogue])
    out = Path(tempfile.mkdtemp()) / f"out.{fmt}"
    check_contract(["export", "--catalog", catalogue, "--format", fmt, "-o", out], [catalogue])
    check_contract(
        ["export", "--catalog", catalogue, "--format", fmt, "-o", catalogue], [catalogue]
    )


def _layout(code, suffix):
    folder = _tmp()
    old = folder / f"old{suffix}"
    old.write_bytes(b"keep")
    check_contract(["draw", code, "-o", old], [old], changes=True)
    check_contract(["embed", code, "-o", folder / f"e{suffix}", "--plain", "--json"])


test_layout, test_layout_slow = pair(
    _layout,
    code=st.one_of(valid_codes.flatmap(mutate), noise),
    suffix=st.sampled_from([".svg", ".png", ".csv", ".npy", ".json", ".txt", ""]),
)
