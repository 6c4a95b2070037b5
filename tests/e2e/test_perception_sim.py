"""Perception on frames rendered by the sim: every object of a paper case recovered."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely

from remp_robot.geometry.collision import symmetry_angles

pytest.importorskip("open3d")
pytest.importorskip("pybullet")

from remp_robot.bench.perception import render as _render  # noqa: E402  (the benchmark's own render)
from remp_robot.config import Config  # noqa: E402
from remp_robot.geometry.footprint import place_vertices  # noqa: E402
from remp_robot.geometry.scene_rules import load_scene  # noqa: E402
from remp_robot.model.frame import write_frame  # noqa: E402
from remp_robot.model.scene import Scene  # noqa: E402
from remp_robot.perception import (BadFrameError, MissingObjectError, associate, make_segmenter,  # noqa: E402
                                   perceive, register_object)
from remp_robot.perception.polygons import area_centroid, signed_area  # noqa: E402
from remp_robot.model.pose import wrap_angle as wrap  # noqa: E402

from tests.conftest import DATA


@pytest.fixture(scope="module")
def case():
    """Case 8.5 (8 objects, some concave) rendered at start and goal, plus the goal
    without its first object."""
    cfg = Config()
    scene = load_scene(DATA / "paper40-8.5.json")
    seg = make_segmenter("depth", cfg.perception)
    f_s, t_s = _render(scene, cfg, None)
    f_g, t_g = _render(scene, cfg, scene.goal_state)
    less = Scene(scene.name, scene.workspace, scene.objects[1:])
    f_m, _ = _render(less, cfg, less.goal_state)
    return {"cfg": cfg, "scene": scene, "frames": (f_s, f_g, f_m), "truth": (t_s, t_g),
            "perceived": tuple(perceive(f, scene.workspace, cfg, seg) for f in (f_s, f_g, f_m))}


def _match_truth(scene, truth, ps):
    """For each true object: the perceived index with the largest IoU, and that IoU."""
    out = []
    for i, spec in enumerate(scene.objects):
        P = shapely.Polygon(place_vertices(spec.polygon, truth[i]))
        ious = [shapely.Polygon(o.polygon).intersection(P).area / shapely.Polygon(o.polygon).union(P).area
                for o in ps.objects]
        out.append((int(np.argmax(ious)), max(ious)))
    return out


@pytest.mark.parametrize("view", [0, 1])
def test_every_object_detected_with_accurate_outline(case, view):
    scene, ps = case["scene"], case["perceived"][view]
    assert len(ps.objects) == scene.n
    hits = _match_truth(scene, case["truth"][view], ps)
    assert len({j for j, _ in hits}) == scene.n  # one perceived object per true object
    assert min(iou for _, iou in hits) > 0.9
    for o in ps.objects:
        assert signed_area(o.polygon) > 0  # CCW
        assert abs(o.height_m - 0.05) < 0.004
        assert o.color.startswith("#") and len(o.color) == 7
        # polygon_local placed at pose is the workspace polygon
        assert np.allclose(place_vertices(o.polygon_local, o.pose), o.polygon, atol=1e-9)


@pytest.mark.parametrize("view", [0, 1])
def test_registration_recovers_true_pose(case, view):
    scene, ps, truth = case["scene"], case["perceived"][view], case["truth"][view]
    for i, (j, _) in enumerate(_match_truth(scene, truth, ps)):
        spec = scene.objects[i]
        reg = register_object(spec.polygon, ps.objects[j], ps.view.grid)
        c_est = area_centroid(place_vertices(spec.polygon, reg.pose))
        c_true = area_centroid(place_vertices(spec.polygon, truth[i]))
        per = 2 * np.pi / reg.symmetry
        dth = (wrap(reg.pose[2] - truth[i][2]) + per / 2) % per - per / 2
        assert np.linalg.norm(c_est - c_true) < 0.003, spec.id
        assert abs(dth) < np.radians(2.0), spec.id
        assert reg.iou > 0.9


def test_association_matches_true_objects_with_shuffled_order(case):
    scene, (ps_s, ps_g, _) = case["scene"], case["perceived"]
    t_s, t_g = case["truth"]
    true_s = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_s, ps_s))}
    true_g = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_g, ps_g))}
    perm = np.random.default_rng(3).permutation(len(ps_g.objects))
    goal = [ps_g.objects[k] for k in perm]
    assoc = associate(ps_s.objects, goal, ps_g.view.grid, case["cfg"].perception)
    assert len(assoc.matches) == scene.n
    for m in assoc.matches:
        i = true_s[m.start]
        assert true_g[int(perm[m.goal])] == i
        # the registration places the start object's own outline at its goal: compare
        # footprints with the truth (the objects move and rotate between the views)
        start_obj = ps_s.objects[m.start]
        placed = shapely.Polygon(place_vertices(start_obj.polygon_local, m.registration.pose))
        true_goal = shapely.Polygon(place_vertices(scene.objects[i].polygon, t_g[i]))
        assert placed.intersection(true_goal).area / placed.union(true_goal).area > 0.9


def test_goal_view_with_a_missing_object_is_refused(case):
    ps_s, _, ps_m = case["perceived"]
    assert len(ps_m.objects) == case["scene"].n - 1
    with pytest.raises(MissingObjectError, match="not in the goal view"):
        associate(ps_s.objects, ps_m.objects, ps_m.view.grid, case["cfg"].perception)


def test_bad_frames_are_refused(case):
    f = case["frames"][0]
    cfg = case["cfg"]
    with pytest.raises(BadFrameError, match="T_camera_in_workspace"):
        perceive(replace(f, T_camera_in_workspace=None), (0.78, 0.52), cfg)
    with pytest.raises(BadFrameError, match="depth"):
        perceive(replace(f, depth_raw=np.zeros_like(f.depth_raw)), (0.78, 0.52), cfg)
    lifted = f.T_camera_in_workspace.copy()
    lifted[2, 3] += 0.2  # a camera pose 20 cm off: no table near z = 0
    with pytest.raises(BadFrameError, match="table"):
        perceive(replace(f, T_camera_in_workspace=lifted), (0.78, 0.52), cfg)
    a = 0.3
    tilt = np.array([[1, 0, 0, 0], [0, np.cos(a), -np.sin(a), 0], [0, np.sin(a), np.cos(a), 0], [0, 0, 0, 1.0]])
    with pytest.raises(BadFrameError, match="table"):
        perceive(replace(f, T_camera_in_workspace=tilt @ f.T_camera_in_workspace), (0.78, 0.52), cfg)


def test_small_table_tilt_is_corrected(case):
    f, cfg = case["frames"][0], case["cfg"]
    a = 0.01
    tilt = np.array([[np.cos(a), 0, np.sin(a), 0], [0, 1, 0, 0], [-np.sin(a), 0, np.cos(a), 0.004], [0, 0, 0, 1.0]])
    ps = perceive(replace(f, T_camera_in_workspace=tilt @ f.T_camera_in_workspace), (0.78, 0.52), cfg)
    assert abs(ps.table.tilt_rad - a) < 0.002
    assert len(ps.objects) == case["scene"].n
    assert all(abs(o.height_m - 0.05) < 0.004 for o in ps.objects)


def _cli(args):
    from typer.testing import CliRunner

    from remp_robot.cli import perceive_cmd  # noqa: F401  (until verbs.py imports it)
    from remp_robot.cli.main import _register, app

    _register()
    return CliRunner().invoke(app, args)


def test_cli_perceive_json(case, tmp_path):
    write_frame(case["frames"][0], tmp_path / "f")
    res = _cli(["perceive", str(tmp_path / "f"), "--json", "--workspace", "0.78", "0.52"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert len(doc["objects"]) == case["scene"].n
    for o in doc["objects"]:
        assert set(o) >= {"polygon", "pose", "height_m", "color"}
        assert signed_area(np.array(o["polygon"])) > 0 and len(o["pose"]) == 3


def test_cli_perceive_bad_input(tmp_path):
    res = _cli(["perceive", str(tmp_path / "nothing"), "--json"])
    assert res.exit_code == 2 and "frame.json" in res.output
    res = _cli(["perceive", str(tmp_path), "--segmenter", "nope"])
    assert res.exit_code == 2


def _turned_state(scene, rng):
    """The start state with every object turned about its centroid (still a valid state)."""
    from remp_robot.geometry.scene_rules import scene_rule_breaks

    for _ in range(200):
        phi = rng.uniform(-np.pi, np.pi, scene.n)
        state = scene.start_state.copy()
        for i, spec in enumerate(scene.objects):
            c = area_centroid(spec.polygon)
            th = state[i, 2]
            R = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])  # noqa: E731
            state[i, :2] += R(th) @ c - R(th + phi[i]) @ c
            state[i, 2] = th + phi[i]
        turned = Scene(scene.name, scene.workspace,
                       tuple(replace(o, goal=state[i]) for i, o in enumerate(scene.objects)))
        if not scene_rule_breaks(turned):
            return state, phi
    raise AssertionError("no valid turned state found")


def test_association_survives_rotated_objects(case):
    """Case 4.1 (4 objects): every object turned in place by a random angle."""
    cfg = case["cfg"]
    scene = load_scene(DATA / "paper40-4.1.json")
    state, phi = _turned_state(scene, np.random.default_rng(7))
    assert np.abs(wrap(phi)).max() > 1.0
    seg = make_segmenter("depth", cfg.perception)
    (f_s, t_s), (f_r, t_r) = _render(scene, cfg, None), _render(scene, cfg, state)
    ps_s, ps_r = perceive(f_s, scene.workspace, cfg, seg), perceive(f_r, scene.workspace, cfg, seg)
    true_s = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_s, ps_s))}
    true_r = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_r, ps_r))}
    assoc = associate(ps_s.objects, ps_r.objects, ps_r.view.grid, cfg.perception)
    assert len(assoc.matches) == scene.n
    for m in assoc.matches:
        i = true_s[m.start]
        assert true_r[m.goal] == i
        # the start object's canonical frame, registered in the turned view, turned by phi,
        # or by phi plus a rotation that maps the true footprint onto itself (a rectangle
        # turned by pi is the same footprint, whatever the perceived outline's noise says)
        d = wrap(m.registration.pose[2] - ps_s.objects[m.start].pose[2] - (t_r[i][2] - t_s[i][2]))
        turns = np.array([0.0, *symmetry_angles(scene.objects[i].polygon)])
        assert np.abs(wrap(d - turns)).min() < np.radians(2.0)


# ----------------------------------------------------------------- the hard cases
CONDITIONS = {"one_color": ("one_color", "default"), "thin": ("thin", "default"),
              "thin_printed": ("thin_printed", "default"), "lighting": ("printed", "side")}


def _cfg(appearance, lighting="default"):
    from remp_robot.config import with_overrides

    return with_overrides(Config(), {"sim": {"appearance": appearance, "lighting": lighting}})


@pytest.fixture(scope="module")
def r52():
    return load_scene(DATA / "paper40-r.5.2.json")


@pytest.mark.parametrize("condition", sorted(CONDITIONS))
def test_hard_conditions_every_object_found_and_matched(r52, condition):
    """Case r.5.2 (a nearly symmetric object among five) rendered start and goal in each
    condition: every object once, nothing extra, matched to the right goal object, the
    goal pose it gets within 3 mm / 2 deg (modulo exact symmetries: no flips)."""
    appearance, light_start = CONDITIONS[condition]
    scene = r52
    cfg_s, cfg_g = _cfg(appearance, light_start), _cfg(appearance)
    (f_s, t_s), (f_g, t_g) = _render(scene, cfg_s, None), _render(scene, cfg_g, scene.goal_state)
    ps_s, ps_g = perceive(f_s, scene.workspace, cfg_g), perceive(f_g, scene.workspace, cfg_g)
    for ps, truth in ((ps_s, t_s), (ps_g, t_g)):
        assert len(ps.objects) == scene.n
        hits = _match_truth(scene, truth, ps)
        assert len({j for j, _ in hits}) == scene.n and min(iou for _, iou in hits) > 0.9
    if appearance.startswith("thin"):
        assert all(abs(o.height_m - 0.015) < 0.003 for o in ps_s.objects)
    true_s = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_s, ps_s))}
    true_g = {j: i for i, (j, _) in enumerate(_match_truth(scene, t_g, ps_g))}
    assoc = associate(ps_s.objects, ps_g.objects, ps_g.view.grid, cfg_g.perception)
    for m in assoc.matches:
        i = true_s[m.start]
        assert true_g[m.goal] == i
        o = ps_s.objects[m.start]
        # where the truth puts the start object's frame at the goal
        d = wrap(o.pose[2] - t_s[i][2])
        c, s = np.cos(t_g[i][2] - t_s[i][2]), np.sin(t_g[i][2] - t_s[i][2])
        rel = o.pose[:2] - place_vertices(np.zeros((1, 2)), t_s[i])[0]
        want_xy = place_vertices(np.zeros((1, 2)), t_g[i])[0] + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
        turns = np.array([0.0, *symmetry_angles(scene.objects[i].polygon)])
        dth = np.abs(wrap(m.registration.pose[2] - (t_g[i][2] + d) - turns))
        assert dth.min() < np.radians(2.0), (scene.objects[i].id, np.degrees(dth.min()))
        if dth.argmin() == 0:
            assert np.linalg.norm(m.registration.pose[:2] - want_xy) < 0.003


def test_tracking_in_the_sim_settles_a_turned_printed_object(r52):
    """thin_printed r.5.2: every known object found again near where it is expected;
    the nearly symmetric o4 turned by pi since the first look is registered turned (its
    print says so), although it was expected unturned."""
    from remp_robot.perception.tracking import track

    cfg = _cfg("thin_printed")
    scene = r52
    f0, t0 = _render(scene, cfg, None)
    ps0 = perceive(f0, scene.workspace, cfg)
    k = [o.id for o in scene.objects].index("o4")
    state = scene.start_state.copy()
    c = area_centroid(scene.objects[k].polygon)
    th = state[k, 2]
    R = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])  # noqa: E731
    state[k, :2] += R(th) @ c - R(th + np.pi) @ c  # turned by pi about its centroid
    state[k, 2] = th + np.pi
    f1, t1 = _render(scene, cfg, state)
    ps1 = perceive(f1, scene.workspace, cfg)
    hits = _match_truth(scene, t0, ps0)
    known = [ps0.objects[j] for j, _ in hits]  # in the scene's order
    tr = track(known, ps1.view, np.array([o.pose for o in known]), cfg.perception)
    assert tr.missing == () and tr.extras == ()
    for i, f in enumerate(tr.found):
        want = wrap(known[i].pose[2] + (t1[i][2] - t0[i][2]))
        assert abs(wrap(f.registration.pose[2] - want)) < np.radians(2.0), scene.objects[i].id
    assert tr.found[k].registration.settled_by == "appearance"


def test_an_8_mm_printed_object_is_found_whole():
    """The thinnest the thin condition makes (8 mm), printed, beside a 15 mm one."""
    from tests.conftest import make_scene, obj, rect

    scene = make_scene(obj("a", rect(0.12, 0.08), [0.25, 0.25, 0.3], [0.25, 0.25, 0.3], height=0.05),
                       obj("b", rect(0.09, 0.06), [0.52, 0.27, -0.4], [0.52, 0.27, -0.4], height=0.02))
    cfg = _cfg("thin_printed", "side")
    frame, truth = _render(scene, cfg, None)
    ps = perceive(frame, scene.workspace, cfg)
    assert len(ps.objects) == 2
    hits = _match_truth(scene, truth, ps)
    assert min(iou for _, iou in hits) > 0.9
    assert sorted(round(o.height_m, 3) for o in ps.objects) == pytest.approx([0.008, 0.015], abs=0.002)


def test_tracking_in_the_sim_finds_an_object_dragged_against_another(r52):
    """Plain r.5.2 after the closed loop's eighth action (`bench loop`, #11
    rerun): the push of o4 dragged o3 13 cm from its goal, turned it by 79 deg and left it
    against o4 and o2 (one segment of the three).  o3 is searched for and found where it
    lies; every other object is tracked where it is."""
    from remp_robot.perception.tracking import track

    cfg = Config()
    scene = r52
    f0, t0 = _render(scene, cfg, None)
    ps0 = perceive(f0, scene.workspace, cfg)
    known = [ps0.objects[j] for j, _ in _match_truth(scene, t0, ps0)]  # in the scene's order
    before = np.array([[0.241225, 0.471813, 0.080288], [0.632225, 0.455568, 0.251954],
                       [0.383155, 0.398935, 0.495703], [0.392067, 0.250692, 0.420775],
                       [0.185051, 0.269541, -0.000287]])  # the truth before the push
    after = np.array([[0.241046, 0.472142, 0.073864], [0.631962, 0.455354, 0.255466],
                      [0.378739, 0.400276, 0.451868], [0.493111, 0.335677, 1.801807],
                      [0.639778, 0.243144, -0.282469]])  # after it
    f1, t1 = _render(scene, cfg, after)
    ps1 = perceive(f1, scene.workspace, cfg)

    def frame_at(i, truth_pose):
        """Known object i's frame when its body is at ``truth_pose``."""
        d = wrap(known[i].pose[2] - t0[i][2])
        rel = np.array([[np.cos(-t0[i][2]), -np.sin(-t0[i][2])], [np.sin(-t0[i][2]), np.cos(-t0[i][2])]]) @ (
            known[i].pose[:2] - t0[i][:2])
        th = truth_pose[2]
        return np.array([*(truth_pose[:2] + np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ rel),
                         th + d])

    expected = np.array([frame_at(i, p) for i, p in enumerate(after)])
    k = [o.id for o in scene.objects].index("o3")
    expected[k] = frame_at(k, before[k])  # the loop expected o3 at its goal, where it was placed
    tr = track(known, ps1.view, expected, cfg.perception)
    assert tr.missing == () and tr.extras == ()
    assert tr.found[k].how == "searched"
    for i, f in enumerate(tr.found):
        want = frame_at(i, t1[i])
        assert np.linalg.norm(f.registration.pose[:2] - want[:2]) < 0.003, scene.objects[i].id
        assert abs(wrap(f.registration.pose[2] - want[2])) < np.radians(2.0), scene.objects[i].id
