"""Random cases: valid, deterministic per seed, non-trivial, solved by their witness."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import iou, place_polygons
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import read_plan
from remp_robot.model.scene import Primitive
from remp_robot.planning.generator import (
    SHAPES,
    GeneratorConfig,
    case_rng,
    generate_case,
    generate_cases,
    nontrivial,
    random_shapes,
)
from remp_robot.planning.lower_bound import dependency_graph


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    return out, generate_cases([4, 6, 8], 2, seed=11, out_dir=out)


def test_files_named_and_valid(cases):
    out, written = cases
    assert sorted(p.name for p in out.glob("*.json")) == [f"gen-{n}.{k}.json" for n in (4, 6, 8) for k in (1, 2)]
    for w in written:
        scene = load_scene(w.path)  # raises on any broken rule
        assert scene.name == w.path.stem
        assert (scene.workspace.width, scene.workspace.depth) == (0.78, 0.52)
        assert json.loads(w.path.read_text())["format"] == "remp-scene/1"
        n = scene.n
        assert n == int(scene.name.split("-")[1].split(".")[0])
        assert int(scene.pushed_mask.sum()) == round(n / 3)
        for o in scene.objects:
            assert 0.02 <= o.height <= 0.06
            assert o.color is not None and o.color.startswith("#")
            poly = shapely.Polygon(o.polygon)
            assert poly.is_valid and poly.exterior.is_ccw
            assert poly.contains(shapely.Point(0, 0))  # the suction point is on the object
            sides = np.ptp(o.polygon, axis=0)
            assert 0.03 <= sides.min() and sides.max() <= 0.26


def test_non_trivial_and_away_from_goal(cases):
    _, written = cases
    for w in written:
        scene = load_scene(w.path)
        g = dependency_graph(scene)
        assert len(g.nodes) == scene.n  # nothing starts at its goal
        assert nontrivial(g, scene.n)
        assert g.lower_bound > scene.n or len(g.edges) >= math.ceil(scene.n / 2)
        assert scene.extra["lower_bound"] == g.lower_bound
        for o in scene.objects:
            a = place_polygons(o.polygon, o.start[None])[0]
            b = place_polygons(o.polygon, o.goal[None])[0]
            assert iou(a, b) <= 0.5


def test_witness_is_a_valid_solution(cases):
    _, written = cases
    for w in written:
        scene = load_scene(w.path)
        plan = read_plan(w.witness_path)
        verdict = check_plan(scene, plan)
        assert verdict.valid, verdict.errors
        assert verdict.reached_goal
        assert plan.n_actions >= w.case.graph.lower_bound
        assert plan.robot_time_s > 0
        for a in plan.actions:
            if scene.objects[scene.index(a.object_id)].primitive is Primitive.PUSH:
                assert a.primitive is Primitive.PUSH


def test_clearance_kept_at_start_and_goal(cases):
    _, written = cases
    for w in written:
        scene = load_scene(w.path)
        model = CollisionModel(scene, Rules.formats())
        for state in (scene.start_state, scene.goal_state):
            polys = model.polygons(state)
            d = shapely.distance(polys[:, None], polys[None, :])
            np.fill_diagonal(d, np.inf)
            assert d.min() >= 0.0029


def test_deterministic_per_seed(cases, tmp_path):
    out, written = cases
    again = generate_cases([4], 2, seed=11, out_dir=tmp_path)
    for a, b in zip(written[:2], again):
        assert a.path.read_text() == b.path.read_text()
        assert a.witness_path.read_text() == b.witness_path.read_text()  # no OMPL timing in it
    other = generate_case(4, case_rng(12, 4, 1), "gen-4.1")
    assert not np.allclose(other.scene.goal_state, written[0].case.scene.goal_state)


def test_case_independent_of_batch(cases, tmp_path):
    # gen-6.1 does not depend on the 4-object cases generated before it.
    out, written = cases
    alone = generate_cases([6], 1, seed=11, out_dir=tmp_path)
    assert alone[0].path.read_text() == (out / "gen-6.1.json").read_text()


def test_shapes_cover_every_kind():
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(20):
        for kind, poly in random_shapes(rng, 6, GeneratorConfig()):
            kinds.add(kind)
            p = shapely.Polygon(poly)
            assert p.is_valid and p.exterior.is_ccw and p.contains(shapely.Point(0, 0))
            if kind in ("L", "T", "U"):
                assert p.convex_hull.area > p.area * 1.05  # really concave
    assert kinds == set(SHAPES)


def test_cli_generate(tmp_path):
    from typer.testing import CliRunner

    from remp_robot.cli.main import _register, app

    _register()
    runner = CliRunner()
    res = runner.invoke(app, ["generate", "--objects", "4..4", "--per-size", "1", "--seed", "5",
                              "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    payload = json.loads(res.stdout)
    assert payload["cases"] == [str(tmp_path / "gen-4.1.json")]
    load_scene(payload["cases"][0])
    for args in (["--objects", "6..4"], ["--objects", "4", "--per-size", "0"], ["--objects", "4..x"],
                 ["--objects", "4", "--push-fraction", "1.5"], ["--objects", "4", "--coverage", "0.3"]):
        bad = runner.invoke(app, ["generate", *args, "--out", str(tmp_path), "--json"])
        assert bad.exit_code == 2, args
        assert bad.stdout == ""


def test_push_fraction_option(tmp_path):
    cfg = GeneratorConfig(push_fraction=0.5)
    case = generate_case(6, case_rng(1, 6, 1), "gen-6.1", cfg)
    assert int(case.scene.pushed_mask.sum()) == 3
    assert verdict_ok(case)


def verdict_ok(case) -> bool:
    v = check_plan(case.scene, case.witness)
    return v.valid and v.reached_goal


def test_dense_cases_of_fifteen_objects_can_be_made():
    """At 35-45 % coverage random placement rarely fits: the grid scan and the free-region
    moves make such cases anyway, still valid, away from goal and solved by their witness."""
    cfg = GeneratorConfig(coverage=(0.35, 0.45))
    case = generate_case(15, case_rng(13, 15, 1), "dense", cfg)
    scene = case.scene
    area = sum(shapely.Polygon(o.polygon).area for o in scene.objects) / (cfg.width_m * cfg.depth_m)
    assert 0.35 <= area <= 0.45 + 1e-6
    formats = CollisionModel(scene, Rules.formats())
    assert formats.state_conflicts(scene.start_state) == [] and formats.state_conflicts(scene.goal_state) == []
    assert not formats.at_goal_mask(scene.start_state).any()
    verdict = check_plan(scene, case.witness)
    assert verdict.valid and verdict.reached_goal
    again = generate_case(15, case_rng(13, 15, 1), "dense", cfg)
    assert np.array_equal(again.scene.start_state, scene.start_state)  # deterministic
