"""Perception accuracy on the paper's 40 cases, rendered by the sim.

For every case, a start and a goal frame are rendered (the sim's noisy D455 at the
survey pose) and perceived from the frame alone.  Ground truth (the sim's object poses)
is used only to score:

- detection: a true footprint has a perceived object with IoU >= 0.5;
- pose error: the case's known polygon registered onto the perceived mask
  (registration gives a pose in the known object frame), against the true pose:
  position error = distance of the placed footprints' centroids, angle error modulo the
  footprint's rotational symmetry;
- mis-associations: start view -> goal view matching (colour, area, height, shape)
  that pairs two different objects, or refuses the case;
- association pose error: the goal pose the association gives each start object (its
  registration onto the goal view, flips settled by appearance) against the truth,
  modulo the footprint's exact symmetries (a flip of a nearly symmetric object counts);
- time: ``perceive`` per frame (after one warm-up frame).

Conditions (``--condition``, repeatable): the sim appearances of
:mod:`remp_robot.backends.sim.appearance` (plain, printed, one_color, thin, thin_printed)
and ``lighting`` (printed tops; the goal under the default light, the start under a low
side light with shadows).

    .venv/bin/python benchmarks/perception_bench.py /work/shared/benchmarks/paper40 \
        --out docs/bench/perception [--condition printed ...] [--segmenter depth] [--sam-timing-frames 2]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time
from pathlib import Path

import numpy as np
import pybullet as p
import shapely

from remp_robot.backends.sim.appearance import is_printed
from remp_robot.backends.sim.cell import SimCell
from remp_robot.config import Config, with_overrides
from remp_robot.errors import InputError
from remp_robot.execution.survey import grab_frame
from remp_robot.geometry.collision import symmetry_angles
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.perception import associate, make_segmenter, perceive, register_object
from remp_robot.perception.polygons import area_centroid
from remp_robot.model.pose import wrap_angle as wrap
from remp_robot.perception.registration import rotational_symmetry

CONDITIONS = {"plain": ("plain", "default", "default"), "printed": ("printed", "default", "default"),
              "one_color": ("one_color", "default", "default"), "thin": ("thin", "default", "default"),
              "thin_printed": ("thin_printed", "default", "default"), "lighting": ("printed", "side", "default")}

log = logging.getLogger("perception_bench")


def render(scene, cfg, state):
    """A frame from the survey pose: the arm is put at ``cell.survey_q`` directly (where
    the survey move ends; simulating the move took most of a render's time)."""
    with SimCell(scene, cfg, state=state) as cell:
        w = cell.world
        for j, q in zip(w.arm_joints, cfg.cell.survey_q):
            p.resetJointState(w.robot, j, q, physicsClientId=w.client)
        frame = grab_frame(cell.camera, cell.robot, cfg)
        truth = cell.world.state()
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
    if is_printed(appearance) or len(a.polygon) != len(b.polygon) or abs(a.height - b.height) > 1e-4:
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


def run_condition(name: str, files: list[Path], args, seg_name: str) -> tuple[dict, list[dict], list]:
    appearance, light_start, light_goal = CONDITIONS[name]
    base = with_overrides(Config(), {"perception": {"segmenter": seg_name}, "sim": {"appearance": appearance}})
    cfgs = {"start": with_overrides(base, {"sim": {"lighting": light_start}}),
            "goal": with_overrides(base, {"sim": {"lighting": light_goal}})}
    cfg = cfgs["goal"]
    seg = make_segmenter(seg_name, cfg.perception)
    per_case, times, pos_err, ang_err, ious, a_pos, a_ang = [], [], [], [], [], [], []
    detected = total = extra = mis = refused = swaps = 0
    warm = False
    sam_frames = []
    for f in files:
        scene = load_scene(f)
        views = {}
        for state_name, state in (("start", None), ("goal", scene.goal_state)):
            frame, truth = render(scene, cfgs[state_name], state)
            if not warm:
                perceive(frame, scene.workspace, cfg, seg)
                warm = True
            t = time.perf_counter()
            ps = perceive(frame, scene.workspace, cfg, seg)
            times.append(time.perf_counter() - t)
            rows = score_view(scene, truth, ps, cfg)
            views[state_name] = (ps, rows, truth)
            if len(sam_frames) < args.sam_timing_frames:
                sam_frames.append((frame, scene.workspace))
            det = [r for r in rows if r[0] >= 0]
            detected += len(det)
            total += len(rows)
            extra += len(ps.objects) - len({r[0] for r in det})
            pos_err += [r[1] for r in det]
            ang_err += [r[2] for r in det]
            ious += [r[3] for r in det]
        (ps_s, rows_s, truth_s), (ps_g, rows_g, truth_g) = views["start"], views["goal"]
        note = ""
        case_mis = case_swaps = 0
        case_assoc = []
        try:
            assoc = associate(ps_s.objects, ps_g.objects, ps_g.view.grid, cfg.perception)
            true_of_s = {r[0]: i for i, r in enumerate(rows_s) if r[0] >= 0}
            true_of_g = {r[0]: i for i, r in enumerate(rows_g) if r[0] >= 0}
            for m in assoc.matches:
                ts, tg = true_of_s.get(m.start, -1), true_of_g.get(m.goal, -2)
                if ts != tg:
                    if ts >= 0 and tg >= 0 and identical(scene, ts, tg, appearance):
                        case_swaps += 1  # look-alikes: either pairing reaches the same table
                    else:
                        case_mis += 1
            case_assoc = association_errors(scene, truth_s, truth_g, rows_s, rows_g, ps_s, assoc)
        except InputError as e:
            refused += 1
            case_mis = scene.n
            note = str(e)
        mis += case_mis
        swaps += case_swaps
        a_pos += [e[0] for e in case_assoc]
        a_ang += [e[1] for e in case_assoc]
        errs = [r[1] for r in rows_s + rows_g if r[0] >= 0]
        per_case.append({"case": scene.name, "objects": scene.n,
                         "detected": sum(r[0] >= 0 for r in rows_s + rows_g), "of": 2 * scene.n,
                         "extra": len(ps_s.objects) + len(ps_g.objects) - sum(r[0] >= 0 for r in rows_s + rows_g),
                         "mis_associations": case_mis, "lookalike_swaps": case_swaps, "max_pos_err_mm": round(1000 * max(errs, default=np.nan), 2),
                         "max_ang_err_deg": round(float(np.degrees(max((r[2] for r in rows_s + rows_g if r[0] >= 0),
                                                                           default=np.nan))), 3),
                         "assoc_max_ang_err_deg": round(float(np.degrees(max((e[1] for e in case_assoc),
                                                                             default=np.nan))), 3),
                         "note": note})
        log.warning("%s %s: %s", name, scene.name, per_case[-1])
    pe, ae = np.array(pos_err) * 1000, np.degrees(np.array(ang_err))
    ape, aae = np.array(a_pos or [np.nan]) * 1000, np.degrees(np.array(a_ang or [np.nan]))

    def stats(x):
        return {"mean": float(np.mean(x)), "p95": float(np.percentile(x, 95)), "max": float(np.max(x))}

    summary = {
        "condition": name, "appearance": appearance, "lighting_start": light_start, "lighting_goal": light_goal,
        "segmenter": seg_name, "cases": len(files), "frames": len(times),
        "detection_rate": detected / total, "objects": total, "extra_detections": extra,
        "mis_associations": mis, "lookalike_swaps": swaps, "refused_cases": refused,
        "pos_err_mm": stats(pe), "ang_err_deg": stats(ae),
        "assoc_pos_err_mm": stats(ape), "assoc_ang_err_deg": stats(aae),
        "assoc_flips": int(np.sum(aae > 90)),
        "polygon_iou": {"mean": float(np.mean(ious)), "min": float(np.min(ious))},
        "time_per_frame_s": stats(times),
        "machine": f"{platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} cores, no GPU",
    }
    return summary, per_case, sam_frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", type=Path, help="folder of remp-scene/1 cases")
    ap.add_argument("--out", type=Path, default=Path("docs/bench/perception"))
    ap.add_argument("--segmenter", default="depth")
    ap.add_argument("--condition", action="append", choices=sorted(CONDITIONS),
                    help="sim condition (repeatable; default: all)")
    ap.add_argument("--case", action="append", help="only these case names (repeatable)")
    ap.add_argument("--sam-timing-frames", type=int, default=0, help="also time SAM (random weights) on N frames")
    ap.add_argument("--limit", type=int, default=0, help="only the first N cases")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    files = sorted(args.cases.glob("*.json"))
    if args.case:
        files = [f for f in files if f.stem in set(args.case)]
    if args.limit:
        files = files[: args.limit]
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.condition or list(CONDITIONS):
        summary, per_case, sam_frames = run_condition(name, files, args, args.segmenter)
        if sam_frames:
            cfg = with_overrides(Config(), {"perception": {"segmenter": "sam"}})
            sam = make_segmenter("sam", cfg.perception)
            st = []
            for frame, ws in sam_frames:
                t = time.perf_counter()
                perceive(frame, ws, cfg, sam)
                st.append(time.perf_counter() - t)
            summary["sam_random_weights_time_per_frame_s"] = {"mean": float(np.mean(st)), "frames": len(st)}
        (args.out / f"results-{args.segmenter}-{name}.json").write_text(
            json.dumps({"summary": summary, "cases": per_case}, indent=1), encoding="utf-8")
        print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
