"""Reading and writing remp-scene/1 and remp-plan/1 (model/io.py, geometry/scene_rules.py).

Every rule of the scene loader must fail with a single-line SceneFormatError that names
the file, the object (where one is at fault) and the rule.  Fixtures are copies of the
shared example and of a few paper40 cases (tests/data/), so the tests do not depend on
anything outside the repository.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from remp_robot.errors import InputError, PlanFormatError, SceneFormatError
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import (
    plan_from_dict,
    plan_to_dict,
    read_plan,
    read_scene_structure,
    scene_from_dict,
    scene_to_dict,
    write_json,
)
from remp_robot.model.scene import Primitive

from tests.conftest import DATA
SCENE_FILES = ["scene-5.1.json", "paper40-4.1.json", "paper40-8.5.json", "paper40-r.4.1.json", "paper40-r.8.3.json"]


def _doc(name: str) -> dict:
    return json.loads((DATA / name).read_text())


@pytest.fixture
def scene_doc() -> dict:
    return _doc("scene-5.1.json")


@pytest.fixture
def plan_doc() -> dict:
    return _doc("plan-5.1.json")


def _write(tmp_path: Path, doc, name: str = "case.json") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def _load_error(tmp_path: Path, doc, name: str = "broken-case.json") -> str:
    """Load ``doc`` from a file and return the SceneFormatError message (one line, naming the file)."""
    path = _write(tmp_path, doc, name)
    with pytest.raises(SceneFormatError) as info:
        load_scene(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1, f"message is not one line: {msg!r}"
    assert str(path) in msg, f"message does not name the file: {msg!r}"
    return msg


# ---------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("name", SCENE_FILES)
def test_scene_round_trip(name):
    doc = _doc(name)
    scene = scene_from_dict(doc, name)
    again = scene_from_dict(scene_to_dict(scene), name)
    assert scene_to_dict(again) == scene_to_dict(scene)
    assert again.name == scene.name == doc["name"]
    assert again.workspace == scene.workspace
    assert again.ids == scene.ids == [o["id"] for o in doc["objects"]]
    for a, b, raw in zip(scene.objects, again.objects, doc["objects"]):
        np.testing.assert_allclose(a.polygon, b.polygon, atol=1e-6)
        np.testing.assert_allclose(a.start, raw["start"], atol=1e-6)
        np.testing.assert_allclose(b.goal, raw["goal"], atol=1e-6)
        assert a.primitive is b.primitive is Primitive(raw["primitive"])
        assert a.height == b.height == raw["height"]
        assert a.color == b.color == raw.get("color")


def test_scene_round_trip_through_files(tmp_path):
    scene = load_scene(DATA / "scene-5.1.json")
    out = tmp_path / "sub" / "copy.json"
    write_json(out, scene_to_dict(scene))
    assert not list(out.parent.glob("*.tmp")), "write_json left its temp file behind"
    again = load_scene(out)
    assert scene_to_dict(again) == scene_to_dict(scene)
    # the written file is the same document as the fixture (up to the 1e-6 rounding)
    assert json.loads(out.read_text()) == scene_to_dict(scene)


def test_scene_unknown_keys_preserved(scene_doc):
    scene_doc["source"] = "hand-made"
    scene_doc["x-lab"] = {"table": "B2", "tags": [1, 2, None]}
    scene_doc["objects"][0]["friction"] = 0.35
    scene_doc["objects"][0]["mass"] = 0.2
    scene_doc["objects"][0]["label"] = "mug"
    scene_doc["objects"][2]["x-mesh"] = {"file": "box.obj", "scale": [1, 1, 1]}
    scene = scene_from_dict(scene_doc)
    out = scene_to_dict(scene)
    assert out["source"] == "hand-made"
    assert out["x-lab"] == {"table": "B2", "tags": [1, 2, None]}
    assert out["objects"][0]["friction"] == 0.35
    assert out["objects"][0]["mass"] == 0.2 and out["objects"][0]["label"] == "mug"
    assert out["objects"][2]["x-mesh"] == {"file": "box.obj", "scale": [1, 1, 1]}
    assert "friction" not in out["objects"][1]
    assert scene_to_dict(scene_from_dict(out)) == out


def test_scene_name_defaults_to_file_stem(tmp_path, scene_doc):
    del scene_doc["name"]
    scene = read_scene_structure(_write(tmp_path, scene_doc, "my-case.json"))
    assert scene.name == "my-case"


def test_integer_ids_are_read_as_strings(scene_doc):
    for k, o in enumerate(scene_doc["objects"]):
        o["id"] = k
    assert scene_from_dict(scene_doc).ids == ["0", "1", "2", "3", "4"]


def test_plan_round_trip(tmp_path, plan_doc):
    plan = plan_from_dict(plan_doc, "plan-5.1.json")
    assert plan.scene == "5.1" and plan.planner == "example" and plan.solved is True
    assert plan.n_actions == len(plan_doc["actions"]) == 10
    for a, raw in zip(plan.actions, plan_doc["actions"]):
        assert a.object_id == raw["object"] and a.primitive.value == raw["primitive"]
        np.testing.assert_allclose(a.path, raw["path"])
    out = plan_to_dict(plan)
    again = plan_from_dict(out)
    assert plan_to_dict(again) == out
    path = tmp_path / "plan.json"
    write_json(path, out)
    assert plan_to_dict(read_plan(path)) == out


def test_plan_times_and_cost_round_trip(plan_doc):
    plan_doc["plan_time_s"] = 12.3
    plan_doc["robot_time_s"] = 28.4
    plan_doc["actions"][0]["cost"] = 1.5
    out = plan_to_dict(plan_from_dict(plan_doc))
    assert out["plan_time_s"] == 12.3 and out["robot_time_s"] == 28.4
    assert out["actions"][0]["cost"] == 1.5


def test_plan_unknown_keys_preserved(plan_doc):
    plan_doc["x-trace"] = {"expanded": 1234, "tiers": [1, 2]}
    plan_doc["seed"] = 7
    out = plan_to_dict(plan_from_dict(plan_doc))
    assert out["x-trace"] == {"expanded": 1234, "tiers": [1, 2]}
    assert out["seed"] == 7


def test_plan_action_unknown_keys_preserved(plan_doc):
    plan_doc["actions"][0]["x-grasp"] = {"cups": 2}
    out = plan_to_dict(plan_from_dict(plan_doc))
    assert out["actions"][0]["x-grasp"] == {"cups": 2}


def test_plan_readers_errors_name_the_file(tmp_path, plan_doc):
    plan_doc["actions"][3]["path"] = [[0.1, 0.2, 0.3], [0.1, float("nan"), 0.3]]
    path = _write(tmp_path, plan_doc, "nan-plan.json")
    with pytest.raises(PlanFormatError) as info:
        read_plan(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg and "action 3" in msg and "o4" in msg
    assert "finite" in msg


@pytest.mark.parametrize("oid", ["\n", "a\nb", "x\r", "\u2028", ""])
def test_plan_errors_with_odd_object_ids_are_one_line(tmp_path, plan_doc, oid):
    # the id of an action used to go into the message as is: a newline in it split the line
    plan_doc["actions"][0]["object"] = oid
    plan_doc["actions"][0]["primitive"] = "lift"
    path = _write(tmp_path, plan_doc, "odd-id-plan.json")
    with pytest.raises(PlanFormatError) as info:
        read_plan(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg and "unknown primitive" in msg, msg
    assert repr(oid) in msg


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.update(format="remp-plan/2"), ["unknown format", "remp-plan/2"]),
    (lambda d: d.pop("actions"), ["missing key 'actions'"]),
    (lambda d: d["actions"][0].update(primitive="lift"), ["unknown primitive 'lift'", "action 0"]),
    (lambda d: d["actions"][0]["path"].append([0.3, 0.2, 0.0]), ["exactly two poses", "action 0"]),
    (lambda d: d["actions"][1].update(path=[[0.5, 0.2, 0.0]]), ["at least two poses", "action 1"]),
    (lambda d: d["actions"][2]["path"][0].pop(), ["three finite numbers", "action 2"]),
])
def test_plan_structure_rules(tmp_path, plan_doc, mutate, words):
    mutate(plan_doc)
    path = _write(tmp_path, plan_doc, "bad-plan.json")
    with pytest.raises(PlanFormatError) as info:
        read_plan(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg
    for w in words:
        assert w in msg, (w, msg)


# ---------------------------------------------------------------------------------------
# the loader's rules, each with a one-line message naming file, object and rule


def test_valid_fixtures_load():
    for name in SCENE_FILES:
        scene = load_scene(DATA / name)
        assert scene.n >= 4


@pytest.mark.parametrize("fmt", ["remp-scene/2", "remp-plan/1", None, 1])
def test_unknown_format(tmp_path, scene_doc, fmt):
    scene_doc["format"] = fmt
    msg = _load_error(tmp_path, scene_doc)
    assert "unknown format" in msg and "remp-scene/1" in msg


def test_missing_format(tmp_path, scene_doc):
    del scene_doc["format"]
    assert "unknown format" in _load_error(tmp_path, scene_doc)


def test_not_an_object(tmp_path):
    assert "JSON object" in _load_error(tmp_path, [1, 2, 3])


def test_not_json(tmp_path):
    msg = _load_error(tmp_path, '{"format": "remp-scene/1", "objects": [', "truncated.json")
    assert "not valid JSON" in msg


def test_not_utf8(tmp_path):
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe\x00{")
    with pytest.raises(SceneFormatError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and len(str(info.value).splitlines()) == 1


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.json"
    with pytest.raises(SceneFormatError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and "cannot read" in str(info.value)


def test_bow_tie_polygon(tmp_path, scene_doc):
    scene_doc["objects"][1]["polygon"] = [[-0.05, -0.05], [0.05, 0.05], [0.05, -0.05], [-0.05, 0.05]]
    msg = _load_error(tmp_path, scene_doc)
    assert "'o1'" in msg and "not simple" in msg and "self-crossing" in msg


def test_degenerate_polygon(tmp_path, scene_doc):
    scene_doc["objects"][1]["polygon"] = [[0, 0], [0.05, 0], [0.1, 0]]  # collinear
    msg = _load_error(tmp_path, scene_doc)
    assert "'o1'" in msg and "not simple" in msg


def test_microscopic_polygon(tmp_path, scene_doc):
    # valid for shapely, but no bigger than 0.01 mm^2: the project's own floor (formats.md sets none);
    # the message used to call it 'not simple (... degenerate: Valid Geometry)'
    scene_doc["objects"][1]["polygon"] = [[0, 0], [0.0001, 0], [0.0001, 0.0001], [0, 0.0001]]
    msg = _load_error(tmp_path, scene_doc)
    assert "'o1'" in msg and "too small" in msg and "Valid Geometry" not in msg


@pytest.mark.parametrize("poly", [[[0, 0], [0.05, 0]], [[0, 0]], [], "square", [[0, 0], [0.1, 0], [0.1]]])
def test_fewer_than_three_vertices(tmp_path, scene_doc, poly):
    scene_doc["objects"][2]["polygon"] = poly
    msg = _load_error(tmp_path, scene_doc)
    assert "'o2'" in msg and "'polygon'" in msg and "at least 3" in msg


def test_overlap_at_start(tmp_path, scene_doc):
    scene_doc["objects"][1]["start"] = list(scene_doc["objects"][0]["start"])
    msg = _load_error(tmp_path, scene_doc)
    assert "'o0'" in msg and "'o1'" in msg and "overlaps" in msg and "at start" in msg


def test_overlap_at_goal(tmp_path, scene_doc):
    scene_doc["objects"][4]["goal"] = list(scene_doc["objects"][3]["goal"])
    msg = _load_error(tmp_path, scene_doc)
    assert "'o3'" in msg and "'o4'" in msg and "overlaps" in msg and "at goal" in msg


def test_several_breaks_are_counted_on_one_line(tmp_path, scene_doc):
    for o in scene_doc["objects"]:
        o["start"] = [0.4, 0.26, 0.0]
    msg = _load_error(tmp_path, scene_doc)
    assert "overlaps" in msg and "more)" in msg


@pytest.mark.parametrize("which", ["start", "goal"])
def test_footprint_off_the_table(tmp_path, scene_doc, which):
    scene_doc["objects"][3][which] = [0.77, 0.26, 0.0]  # o3 is 0.26 m long: half of it hangs over x = 0.78
    msg = _load_error(tmp_path, scene_doc)
    assert "'o3'" in msg and "off the table" in msg and f"at {which}" in msg


def test_touching_the_table_edge_is_allowed(tmp_path, scene_doc):
    # o1 is a 0.21312 x 0.17006 rectangle: at theta = 0 its left edge touches x = 0 at x = 0.10656;
    # 0.05 mm further out is inside the 0.1 mm tolerance, 0.2 mm is not
    for dx, ok in ((0.0, True), (-0.00005, True), (-0.0002, False)):
        doc = copy.deepcopy(scene_doc)
        doc["objects"] = [doc["objects"][1]]
        doc["objects"][0]["start"] = [0.10656 + dx, 0.1, 0.0]
        path = _write(tmp_path, doc, "edge.json")
        if ok:
            load_scene(path)
        else:
            msg = _load_error(tmp_path, doc)
            assert "'o1'" in msg and "off the table at start" in msg


@pytest.mark.parametrize("prim", ["lift", "Push", "", None, 3, ["push"]])
def test_unknown_primitive(tmp_path, scene_doc, prim):
    scene_doc["objects"][4]["primitive"] = prim
    msg = _load_error(tmp_path, scene_doc)
    assert "'o4'" in msg and "unknown primitive" in msg and "pick_place" in msg


@pytest.mark.parametrize("key", ["id", "polygon", "height", "primitive", "start", "goal"])
def test_missing_object_key(tmp_path, scene_doc, key):
    del scene_doc["objects"][2][key]
    msg = _load_error(tmp_path, scene_doc)
    assert f"missing key {key!r}" in msg
    assert ("object #2" if key == "id" else "'o2'") in msg


@pytest.mark.parametrize("key", ["workspace", "objects"])
def test_missing_scene_key(tmp_path, scene_doc, key):
    del scene_doc[key]
    assert f"missing key {key!r}" in _load_error(tmp_path, scene_doc)


@pytest.mark.parametrize("key", ["width", "depth"])
def test_missing_workspace_key(tmp_path, scene_doc, key):
    del scene_doc["workspace"][key]
    msg = _load_error(tmp_path, scene_doc)
    assert "workspace" in msg and f"missing key {key!r}" in msg


def test_duplicate_id(tmp_path, scene_doc):
    scene_doc["objects"][3]["id"] = "o1"
    msg = _load_error(tmp_path, scene_doc)
    assert "'o1'" in msg and "duplicate id" in msg


def test_duplicate_id_int_and_string(tmp_path, scene_doc):
    scene_doc["objects"][0]["id"] = "7"
    scene_doc["objects"][1]["id"] = 7
    assert "duplicate id" in _load_error(tmp_path, scene_doc)


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("where, value, words", [
    (("objects", 0, "start", 0), NAN, ["'o0'", "start", "finite"]),
    (("objects", 1, "goal", 2), INF, ["'o1'", "goal", "finite"]),
    (("objects", 2, "start", 1), -INF, ["'o2'", "start", "finite"]),
    (("objects", 3, "polygon", 1, 0), NAN, ["'o3'", "polygon", "finite"]),
    (("objects", 4, "polygon", 0, 1), INF, ["'o4'", "polygon", "finite"]),
    (("objects", 0, "height"), NAN, ["'o0'", "height"]),
    (("objects", 0, "height"), INF, ["'o0'", "height"]),
    (("objects", 1, "mass"), NAN, ["'o1'", "mass"]),
    (("workspace", "width"), NAN, ["workspace", "width"]),
    (("workspace", "depth"), INF, ["workspace", "depth"]),
    # a JSON integer too big for a float (math.isfinite raised OverflowError before the fix)
    (("objects", 0, "start", 0), 10**400, ["'o0'", "start", "finite"]),
    (("objects", 2, "height"), 10**400, ["'o2'", "height"]),
    (("workspace", "width"), -(10**400), ["workspace", "width"]),
    # strings and booleans are not numbers either
    (("objects", 0, "start", 0), "0.2", ["'o0'", "start", "finite"]),
    (("objects", 0, "goal", 1), True, ["'o0'", "goal", "finite"]),
])
def test_non_finite_numbers(tmp_path, scene_doc, where, value, words):
    node = scene_doc
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    text = json.dumps(scene_doc)  # writes NaN / Infinity literals, which json.loads reads back
    msg = _load_error(tmp_path, text)
    for w in words:
        assert w in msg, (w, msg)


def test_integer_literal_over_the_digit_limit(tmp_path, scene_doc):
    # json.loads raises a bare ValueError for a > 4300-digit integer (not JSONDecodeError)
    text = json.dumps(scene_doc).replace('"height": 0.033', '"height": ' + "9" * 5000, 1)
    assert "9" * 5000 in text
    assert "not valid JSON" in _load_error(tmp_path, text)


def test_deeply_nested_junk(tmp_path, scene_doc):
    text = json.dumps(scene_doc).replace('"#e6194b"', "[" * 100_000 + "]" * 100_000, 1)
    msg = _load_error(tmp_path, text)
    assert "not valid JSON" in msg or "'o0'" in msg


def test_bad_optional_keys(tmp_path, scene_doc):
    for key, value, word in (("color", "red", "color"), ("mass", -1, "mass"), ("label", 5, "label")):
        doc = copy.deepcopy(scene_doc)
        doc["objects"][1][key] = value
        msg = _load_error(tmp_path, doc)
        assert "'o1'" in msg and word in msg


def test_error_messages_quote_odd_ids_on_one_line(tmp_path, scene_doc):
    scene_doc["objects"][1]["id"] = "bad\nid\r\u2028x"
    scene_doc["objects"][1]["primitive"] = "lift"
    msg = _load_error(tmp_path, scene_doc)
    assert "unknown primitive" in msg


# ---------------------------------------------------------------------------------------
# orientation


def _ccw(poly: np.ndarray) -> bool:
    return shapely.Polygon(poly).exterior.is_ccw


@pytest.mark.parametrize("name", SCENE_FILES)
def test_clockwise_polygons_normalised_to_ccw(tmp_path, name):
    doc = _doc(name)
    original = scene_from_dict(doc)
    for o in doc["objects"]:
        o["polygon"] = o["polygon"][::-1]
        assert not _ccw(np.array(o["polygon"]))
    scene = load_scene(_write(tmp_path, doc))
    for a, b in zip(scene.objects, original.objects):
        assert _ccw(a.polygon)
        # the same footprint: same vertices, in the same cyclic order as the CCW original
        assert shapely.Polygon(a.polygon).equals(shapely.Polygon(b.polygon))
        assert {tuple(p) for p in a.polygon} == {tuple(p) for p in b.polygon}
    # and writing it back gives counter-clockwise polygons
    for o in scene_to_dict(scene)["objects"]:
        assert _ccw(np.array(o["polygon"]))


def test_ccw_input_is_kept_as_is(scene_doc):
    scene = scene_from_dict(scene_doc)
    for o, raw in zip(scene.objects, scene_doc["objects"]):
        np.testing.assert_array_equal(o.polygon, np.array(raw["polygon"]))


def test_closed_ring_is_accepted(tmp_path, scene_doc):
    poly = scene_doc["objects"][1]["polygon"]
    scene_doc["objects"][1]["polygon"] = poly + [poly[0]]
    scene = load_scene(_write(tmp_path, scene_doc))
    assert len(scene.objects[1].polygon) == 4


def test_concave_polygon_is_accepted(scene_doc):
    # o4 is an L shape: non-convex polygons are allowed
    scene = scene_from_dict(scene_doc)
    poly = shapely.Polygon(scene.objects[4].polygon)
    assert poly.is_valid and poly.convex_hull.area > poly.area * 1.05


def test_every_error_is_an_input_error():
    assert issubclass(SceneFormatError, InputError) and issubclass(PlanFormatError, InputError)
    assert math.isnan(NAN)
