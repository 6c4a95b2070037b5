"""``bench perception``: perception on sim renders of benchmark cases, scored by the sim's truth.

For every case and condition, a start and a goal frame are rendered (the sim's noisy
D455 at the survey pose) and perceived from the frame alone.  Ground truth (the sim's
object poses) is used only to score:

- detection: a true footprint has a perceived object with IoU >= 0.5;
- pose error: the case's known polygon registered onto the perceived mask, against the
  true pose (position: the placed footprints' centroids; angle: modulo the footprint's
  rotational symmetry);
- mis-associations: start -> goal matching (colour, area, height, shape) that pairs two
  different objects (look-alikes swapped count apart), or refuses the case;
- association angle error: the goal pose the association gives each start object, modulo
  the footprint's exact symmetries (a flip of a nearly symmetric object counts);
- time: ``perceive`` per frame.

Conditions (the rows' ``planner`` column): the sim appearances (plain, printed,
one_color, thin, thin_printed) and ``lighting`` (printed tops; the start under a low side
light with shadows).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p
import shapely

from remp_robot.backends.cell import make_cell, true_world
from remp_robot.execution.survey import grab_frame
from remp_robot.geometry.collision import symmetry_angles
from remp_robot.geometry.footprint import place_vertices
from remp_robot.model.pose import wrap_angle as wrap
from remp_robot.perception import register_object
from remp_robot.perception.polygons import area_centroid
from remp_robot.perception.registration import rotational_symmetry
from remp_robot.bench.isolation import call_isolated
from remp_robot.bench.rows import Status
from remp_robot.bench.sweep import Outcome, Task, crash_figures, failure, one_line
from remp_robot.config import Config, with_overrides

log = logging.getLogger(__name__)

PRINTED = ("printed", "thin_printed")  # the appearances whose tops tell look-alikes apart

CONDITIONS = {"plain": ("plain", "default", "default"), "printed": ("printed", "default", "default"),
              "one_color": ("one_color", "default", "default"), "thin": ("thin", "default", "default"),
              "thin_printed": ("thin_printed", "default", "default"), "lighting": ("printed", "side", "default")}


def render(scene, cfg, state):
    """A frame from the survey pose: the arm is put at ``cell.survey_q`` directly (where
    the survey move ends; simulating the move took most of a render's time)."""
    with make_cell("sim", cfg, scene=scene, state=state) as cell:
        w = true_world(cell)
        for j, q in zip(w.arm_joints, cfg.cell.survey_q):
            p.resetJointState(w.robot, j, q, physicsClientId=w.client)
        frame = grab_frame(cell.camera, cell.robot, cfg)
        truth = w.state()
    return frame, truth


def score_view(scene, truth, perceived, cfg):
    """Per true object: (detected index or -1, position error m, angle error rad, polygon IoU)."""
    polys = [shapely.Polygon(o.polygon) for o in perceived.objects]
    rows = []
    for i, spec in enumerate(scene.objects):
        P = shapely.Polygon(place_vertices(spec.polygon, truth[i]))
        ious = [p.intersection(P).area / p.union(P).area if p.is_valid else 0.0 for p in polys]
        j = int(np.argmax(ious)) if ious else -1
        if j < 0 or ious[j] < 0.5:
            rows.append((-1, np.nan, np.nan, 0.0))
            continue
        # pose accuracy of the outline: turns by a near-symmetry (<= 1 % of the area) are
        # folded here; flips are scored on the association (association_errors)
        reg = register_object(spec.polygon, perceived.objects[j], perceived.view.grid,
                              step_rad=cfg.perception.registration_step_rad,
                              symmetry=rotational_symmetry(spec.polygon))
        c_est = area_centroid(place_vertices(spec.polygon, reg.pose))
        c_true = area_centroid(place_vertices(spec.polygon, truth[i]))
        per = 2 * np.pi / reg.symmetry
        dth = float((wrap(reg.pose[2] - truth[i][2]) + per / 2) % per - per / 2)
        rows.append((j, float(np.linalg.norm(c_est - c_true)), abs(dth), ious[j]))
    return rows


def identical(scene, i, k, appearance) -> bool:
    """Whether true objects i and k look the same in this condition: one outline (same
    vertex count and sorted edge lengths within 1 mm), one height, one colour, plain tops."""
    a, b = scene.objects[i], scene.objects[k]
    if appearance in PRINTED or len(a.polygon) != len(b.polygon) or abs(a.height - b.height) > 1e-4:
        return False
    if appearance != "one_color" and a.color != b.color:
        return False
    ea = np.sort(np.linalg.norm(np.roll(a.polygon, -1, axis=0) - a.polygon, axis=1))
    eb = np.sort(np.linalg.norm(np.roll(b.polygon, -1, axis=0) - b.polygon, axis=1))
    return bool(np.all(np.abs(ea - eb) < 0.001))


def se2(p):
    c, s = np.cos(p[2]), np.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0, 0, 1.0]])


def association_errors(scene, truth_s, truth_g, rows_s, rows_g, ps_s, assoc):
    """Per match: (position error m, angle error rad) of the goal pose it gives the start
    object, against the truth, modulo the true footprint's exact symmetries."""
    true_of_s = {r[0]: i for i, r in enumerate(rows_s) if r[0] >= 0}
    out = []
    for m in assoc.matches:
        i = true_of_s.get(m.start)
        if i is None:
            continue
        spec = scene.objects[i]
        local = np.linalg.inv(se2(truth_s[i])) @ se2(ps_s.objects[m.start].pose)  # perceived frame in the object's
        best = None
        for a in (0.0,) + symmetry_angles(spec.polygon):
            c_obj = area_centroid(spec.polygon)
            sym = se2([0, 0, a])
            sym[:2, 2] = c_obj - sym[:2, :2] @ c_obj  # the turn about the footprint's centroid
            want = se2(truth_g[i]) @ sym @ local
            got = se2(m.registration.pose)
            c_local = area_centroid(ps_s.objects[m.start].polygon_local)
            pw = want[:2, :2] @ c_local + want[:2, 2]
            pg = got[:2, :2] @ c_local + got[:2, 2]
            da = abs(float(wrap(np.arctan2(got[1, 0], got[0, 0]) - np.arctan2(want[1, 0], want[0, 0]))))
            e = (float(np.linalg.norm(pw - pg)), da)
            if best is None or e[1] < best[1]:
                best = e
        out.append(best)
    return out


@dataclass(frozen=True)
class PerceptionSpec:
    segmenter: str = "depth"
    timeout_s: float = 600.0


def settings(spec: PerceptionSpec) -> dict[str, Any]:
    return {"bench": "perception", "segmenter": spec.segmenter, "timeout_s": spec.timeout_s}


def perceive_case(scene, condition: str, seg_name: str) -> dict[str, Any]:
    """Both frames of one case under ``condition``: the figures of a perception row."""
    from remp_robot.errors import InputError
    from remp_robot.perception import associate, make_segmenter, perceive

    appearance, light_start, light_goal = CONDITIONS[condition]
    base = with_overrides(Config(), {"perception": {"segmenter": seg_name}, "sim": {"appearance": appearance}})
    cfgs = {"start": with_overrides(base, {"sim": {"lighting": light_start}}),
            "goal": with_overrides(base, {"sim": {"lighting": light_goal}})}
    cfg = cfgs["goal"]
    seg = make_segmenter(seg_name, cfg.perception)
    views, times = {}, []
    for state_name, state in (("start", None), ("goal", scene.goal_state)):
        frame, truth = render(scene, cfgs[state_name], state)
        t = time.perf_counter()
        ps = perceive(frame, scene.workspace, cfg, seg)
        times.append(time.perf_counter() - t)
        views[state_name] = (ps, score_view(scene, truth, ps, cfg), truth)
    (ps_s, rows_s, truth_s), (ps_g, rows_g, truth_g) = views["start"], views["goal"]
    note, mis, swaps, case_assoc = "", 0, 0, []
    try:
        assoc = associate(ps_s.objects, ps_g.objects, ps_g.view.grid, cfg.perception)
        true_of_s = {r[0]: i for i, r in enumerate(rows_s) if r[0] >= 0}
        true_of_g = {r[0]: i for i, r in enumerate(rows_g) if r[0] >= 0}
        for m in assoc.matches:
            ts, tg = true_of_s.get(m.start, -1), true_of_g.get(m.goal, -2)
            if ts != tg:
                if ts >= 0 and tg >= 0 and identical(scene, ts, tg, appearance):
                    swaps += 1  # look-alikes: either pairing reaches the same table
                else:
                    mis += 1
        case_assoc = association_errors(scene, truth_s, truth_g, rows_s, rows_g, ps_s, assoc)
    except InputError as e:
        mis, note = scene.n, str(e)
    both = rows_s + rows_g
    det = [r for r in both if r[0] >= 0]
    return {"n_objects": scene.n, "detected": len(det), "of": 2 * scene.n,
            "extra": len(ps_s.objects) + len(ps_g.objects) - len(det), "mis_associations": mis,
            "lookalike_swaps": swaps,
            "worst_position_error_m": round(max(r[1] for r in det), 6) if det else None,
            "worst_angle_error_rad": round(max(r[2] for r in det), 6) if det else None,
            "assoc_worst_angle_error_rad": round(max(e[1] for e in case_assoc), 6) if case_assoc else None,
            "perceive_s": round(float(np.mean(times)), 3), "note": note}


def run(task: Task, spec: PerceptionSpec) -> Outcome:
    t0 = time.monotonic()
    res = call_isolated(perceive_case, (task.case.scene, task.planner, spec.segmenter), spec.timeout_s, task.start)
    wall = time.monotonic() - t0
    if bad := failure(res, spec.timeout_s):
        return Outcome(bad[0], crash_figures("perception", task, wall), bad[1])
    figures = dict(res.message[1])
    note = figures.pop("note")
    figures["wall_s"] = round(wall, 2)
    if res.left_behind:
        return Outcome(Status.CRASHED, figures, f"left {res.left_behind} behind")
    ok = figures["detected"] == figures["of"] and figures["mis_associations"] == 0
    if ok:
        return Outcome(Status.SOLVED, figures)
    why = note or (f"{figures['of'] - figures['detected']} of {figures['of']} objects not found"
                   if figures["detected"] < figures["of"] else f"{figures['mis_associations']} mis-associations")
    return Outcome(Status.UNSOLVED, figures, one_line(why))

