"""Property-based fuzzing of the readers, the plan validator and ``check``.

Starting from valid fixtures (tests/data/), hypothesis mutates documents (deletes keys,
changes types, inserts NaN/inf/huge integers/strings/nested junk, duplicates objects and
ids, reorders/shrinks/bends polygons, nudges numbers so that geometry rules trip) and
texts (truncation, flipped and inserted bytes, random bytes).  Every outcome must be
either success or an :class:`InputError` whose message is one line naming the file;
any other exception is a bug.  Examples are derandomised (CI-stable) and the database
is off, so every run tests the same examples.
"""
from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from remp_robot.errors import InputError
from remp_robot.geometry.plan_check import PlanVerdict, check_plan
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import read_plan

from tests.conftest import DATA
SCENES = {name: json.loads((DATA / name).read_text()) for name in
          ("scene-5.1.json", "paper40-4.1.json", "paper40-r.4.1.json")}
SCENE_51 = SCENES["scene-5.1.json"]
PLAN_51 = json.loads((DATA / "plan-5.1.json").read_text())
SCENE_OBJ = load_scene(DATA / "scene-5.1.json")
WORK = Path(tempfile.mkdtemp(prefix="remp-fuzz-"))

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")  # shapely overflow on 1e308 coordinates


def fuzz_settings(n: int):
    return settings(max_examples=n, derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# --------------------------------------------------------------------------- junk values

HUGE_INT = 10**400
ATOMS = [None, True, False, 0, -1, 1, 2, HUGE_INT, -HUGE_INT, float("nan"), float("inf"), float("-inf"),
         -0.0, 1e308, -1e308, 5e-324, 1e-12, 0.5, "", "x", "NaN", "Infinity", "#zzzzzz", "#E6194B", "\n",
         "push", "pick_place", "remp-scene/1", "remp-plan/1", "o0", "o1", "o4", [], {}, [[]], [None], [0, 0],
         [0, 0, 0], [0.3, 0.2, 0.1, 0.0], [[0, 0], [0, 0], [0, 0]], [[0, 0], [0.1, 0], [0, 0.1]],
         {"a": [1, {"b": None}]}, [[[[[[]]]]]], "a" * 300]
junk = st.one_of(
    st.sampled_from(ATOMS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=6),
    st.recursive(st.none() | st.booleans() | st.floats() | st.text(max_size=3),
                 lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c, max_size=3),
                 max_leaves=6),
)
nudge = st.one_of(
    st.sampled_from([1e-4, -1e-4, 1e-3, -1e-3, 0.01, -0.01, 0.05, -0.05, 0.2, -0.2, 1.0, -1.0, math.pi, -math.pi]),
    st.floats(min_value=-0.5, max_value=0.5, allow_nan=False),
)
scale = st.sampled_from([0.0, -1.0, 0.5, 2.0, 1e-6, 1e6, 1e300])
extreme = st.sampled_from([float("nan"), float("inf"), float("-inf"), HUGE_INT, -HUGE_INT, 10**20, 1e308, -1e308,
                           5e-324, 0, -0.0, True, "0.5", None])


def _nodes(doc, path=()):
    """Every (path, value) in a JSON document, the root included."""
    yield path, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _nodes(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _nodes(v, path + (i,))


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


def _set(doc, path, value):
    if not path:
        return value
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _mutate_at(data, doc, path):
    """One mutation of the node at ``path``; returns the (possibly new) document."""
    value = _get(doc, path)
    parent = _get(doc, path[:-1]) if path else None
    ops = ["replace", "delete", "add_key", "retype"]
    if isinstance(value, list):
        ops += ["shrink", "permute", "duplicate_item", "reverse", "swap"]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        ops += ["nudge", "nudge", "nudge", "scale", "extreme", "extreme"]
    op = data.draw(st.sampled_from(ops), label="op")
    if op == "replace":
        return _set(doc, path, copy.deepcopy(data.draw(junk, label="junk")))  # ATOMS hold mutable lists
    if op == "delete":
        if isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, list):
            parent.pop(path[-1])
        return doc
    if op == "add_key":
        target = value if isinstance(value, dict) else parent if isinstance(parent, dict) else None
        if target is not None:
            target[data.draw(st.sampled_from(["x-extra", "id", "format", "polygon", "start", "cost", ""]))] = \
                copy.deepcopy(data.draw(junk))
        return doc
    if op == "retype":
        if isinstance(value, list):
            new = {str(i): v for i, v in enumerate(value)}
        elif isinstance(value, dict):
            new = list(value.values())
        elif isinstance(value, str):
            new = [value]
        else:
            new = json.dumps(value)
        return _set(doc, path, new)
    if op == "shrink":
        return _set(doc, path, value[:data.draw(st.integers(0, max(0, len(value) - 1)))])
    if op == "permute":
        return _set(doc, path, data.draw(st.permutations(value)))
    if op == "reverse":
        return _set(doc, path, value[::-1])
    if op == "swap":
        if len(value) >= 2:
            i = data.draw(st.integers(0, len(value) - 1))
            j = data.draw(st.integers(0, len(value) - 1))
            value[i], value[j] = value[j], value[i]
        return doc
    if op == "duplicate_item":
        if value:
            i = data.draw(st.integers(0, len(value) - 1))
            value.insert(data.draw(st.integers(0, len(value))), copy.deepcopy(value[i]))
        return doc
    if op in ("nudge", "scale"):
        delta = data.draw(nudge if op == "nudge" else scale)
        try:
            return _set(doc, path, value + delta if op == "nudge" else value * delta)
        except OverflowError:  # 10**400 + 0.1: the mutation itself cannot be made
            return doc
    if op == "extreme":
        return _set(doc, path, data.draw(extreme, label="extreme"))
    raise AssertionError(op)


def _mutate(data, doc, focus: tuple[str, ...]):
    """1-4 mutations; a node is drawn from the whole document or from a focus subtree
    (objects, polygons, poses, actions, paths) so that the rules deep inside get hit."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 4), label="n_mutations")):
        nodes = [p for p, _ in _nodes(doc)]
        where = data.draw(st.sampled_from(("any",) + focus), label="focus")
        if where != "any":
            focused = [p for p in nodes if p and p[-1] == where] or nodes
            if not data.draw(st.booleans(), label="focus itself"):  # else somewhere inside it
                nodes = [p for p in nodes if any(p[:len(f)] == f for f in focused)]
            else:
                nodes = focused
        path = data.draw(st.sampled_from(nodes), label="path")
        doc = _mutate_at(data, doc, path)
    return doc


def _dumps(doc) -> str:
    return json.dumps(doc)  # allow_nan: NaN / Infinity literals, which json.loads reads back


def _flip(raw: bytes, flips) -> bytes:
    out = bytearray(raw)
    for i, b in flips:
        out[i] = b
    return bytes(out)


def _text_variants(text: str):
    raw = text.encode()
    # mostly JSON-ish bytes (digits, signs, brackets), so that many flips still parse
    byte = st.one_of(st.sampled_from(list(b"0123456789-+.eE,:[]{}\" nNtf")), st.integers(0, 255))
    return st.one_of(
        st.integers(0, len(raw)).map(lambda n: raw[:n]),  # truncated
        st.lists(st.tuples(st.integers(0, len(raw) - 1), byte), min_size=1, max_size=4).map(
            lambda flips: _flip(raw, flips)),
        st.tuples(st.integers(0, len(raw)), st.binary(min_size=1, max_size=8)).map(
            lambda t: raw[:t[0]] + t[1] + raw[t[0]:]),  # inserted bytes
        st.binary(max_size=64),  # random bytes
        st.sampled_from([b"", b"null", b"[]", b"{}", b"\xef\xbb\xbf" + raw, raw.replace(b"0.", b"0,", 1),
                         raw + b"garbage", raw.decode().encode("utf-16"), b"[" * 50_000,
                         raw.replace(b'"height": ', b'"height": ' + b"9" * 5000 + b', "x-h": ', 1),  # > 4300 digits
                         raw.replace(b": 0.", b": 1" + b"0" * 400 + b".", 1)]),  # 1e400 -> inf
    )


def _outcome(fn, path: Path):
    """Run ``fn``; success, or an InputError whose message is one line naming ``path``."""
    try:
        out = fn()
    except InputError as e:
        msg = str(e)
        assert len(msg.splitlines()) == 1, f"not one line: {msg!r}"
        assert str(path) in msg, f"file not named: {msg!r}"
        event(f"{type(e).__name__}: {_rule(msg[len(str(path)):])}")
        return None
    event("read ok")
    return out


def _rule(msg: str) -> str:
    for word in ("not valid JSON", "cannot read", "unknown format", "missing key", "duplicate id", "overlaps",
                 "off the table", "not simple", "'polygon'", "primitive", "finite", "height", "workspace",
                 "color", "mass", "label", "poses", "JSON object", "must be"):
        if word in msg:
            return word
    return "other"


# --------------------------------------------------------------------------- the readers

SCENE_FOCUS = ("objects", "polygon", "start", "goal", "workspace", "id")
PLAN_FOCUS = ("actions", "path", "object", "primitive")


@fuzz_settings(1500)
@given(data=st.data(), name=st.sampled_from(sorted(SCENES)))
def test_fuzz_scene_documents(data, name):
    doc = _mutate(data, SCENES[name], SCENE_FOCUS)
    path = WORK / "fuzz-scene.json"
    path.write_text(_dumps(doc))
    scene = _outcome(lambda: load_scene(path), path)
    if scene is not None:
        assert scene.n >= 1 and all(o.polygon.shape[1] == 2 for o in scene.objects)


@fuzz_settings(800)
@given(blob=_text_variants(_dumps(SCENE_51)))
def test_fuzz_scene_text(blob):
    path = WORK / "fuzz-scene-text.json"
    path.write_bytes(blob)
    _outcome(lambda: load_scene(path), path)


@fuzz_settings(1200)
@given(data=st.data())
def test_fuzz_plan_documents_and_check(data):
    doc = _mutate(data, PLAN_51, PLAN_FOCUS)
    path = WORK / "fuzz-plan.json"
    path.write_text(_dumps(doc))
    plan = _outcome(lambda: read_plan(path), path)
    if plan is not None:
        verdict = check_plan(SCENE_OBJ, plan)
        event(f"check_plan: valid={verdict.valid} reached={verdict.reached_goal}")
        assert isinstance(verdict, PlanVerdict)
        assert isinstance(verdict.valid, bool) and isinstance(verdict.reached_goal, bool)
        assert verdict.valid == (not verdict.errors) and all(isinstance(e, str) for e in verdict.errors)


@fuzz_settings(500)
@given(blob=_text_variants(_dumps(PLAN_51)))
def test_fuzz_plan_text(blob):
    path = WORK / "fuzz-plan-text.json"
    path.write_bytes(blob)
    plan = _outcome(lambda: read_plan(path), path)
    if plan is not None:
        assert isinstance(check_plan(SCENE_OBJ, plan), PlanVerdict)


# --------------------------------------------------------------------------- the CLI, in process

_runner = CliRunner()


def _app():
    from remp_robot.cli.main import _register, app

    _register()
    return app


@fuzz_settings(300)
@given(data=st.data(), which=st.sampled_from(["scene", "plan", "scene-text", "plan-text"]))
def test_fuzz_check_command(data, which):
    scene_path, plan_path = WORK / "cli-scene.json", WORK / "cli-plan.json"
    scene_text, plan_text = _dumps(SCENE_51).encode(), _dumps(PLAN_51).encode()
    if which == "scene":
        scene_text = _dumps(_mutate(data, SCENE_51, SCENE_FOCUS)).encode()
    elif which == "plan":
        plan_text = _dumps(_mutate(data, PLAN_51, PLAN_FOCUS)).encode()
    elif which == "scene-text":
        scene_text = data.draw(_text_variants(scene_text.decode()))
    else:
        plan_text = data.draw(_text_variants(plan_text.decode()))
    scene_path.write_bytes(scene_text)
    plan_path.write_bytes(plan_text)
    result = _runner.invoke(_app(), ["check", str(scene_path), str(plan_path), "--json"])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in (0, 1, 2)
    event(f"check exit {result.exit_code}")
    assert "Traceback" not in result.stderr
    if result.exit_code == 2:
        assert result.stdout == ""
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and (str(scene_path) in lines[0] or str(plan_path) in lines[0]), result.stderr
    else:
        assert len(result.stdout.splitlines()) == 1
        out = json.loads(result.stdout)
        assert set(out) >= {"valid", "reached_goal", "errors"}
        assert isinstance(out["valid"], bool) and isinstance(out["reached_goal"], bool)
        assert out["valid"] == (not out["errors"])
        assert result.exit_code == (0 if out["valid"] and out["reached_goal"] else 1)
