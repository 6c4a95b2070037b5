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
- time: ``perceive`` per frame (after one warm-up frame).

    .venv/bin/python benchmarks/perception_bench.py /work/shared/benchmarks/paper40 \
        --out docs/bench/perception [--segmenter depth] [--sam-timing-frames 2]
"""
from __future__ import annotations

import argparse
import json
import logging
import platform
import time
from pathlib import Path

import numpy as np
import shapely

from remp_robot.backends.sim.cell import SimCell
from remp_robot.config import Config, with_overrides
from remp_robot.errors import InputError
from remp_robot.execution.survey import go_to_survey, grab_frame
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.perception import associate, make_segmenter, perceive, register_object
from remp_robot.perception.polygons import area_centroid
from remp_robot.perception.registration import wrap

log = logging.getLogger("perception_bench")


def render(scene, cfg, state):
    with SimCell(scene, cfg, state=state) as cell:
        go_to_survey(cell.robot, cfg, scene.workspace)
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
        reg = register_object(spec.polygon, perceived.objects[j], perceived.view.grid,
                              step_rad=cfg.perception.registration_step_rad)
        c_est = area_centroid(place_vertices(spec.polygon, reg.pose))
        c_true = area_centroid(place_vertices(spec.polygon, truth[i]))
        per = 2 * np.pi / reg.symmetry
        dth = float((wrap(reg.pose[2] - truth[i][2]) + per / 2) % per - per / 2)
        rows.append((j, float(np.linalg.norm(c_est - c_true)), abs(dth), ious[j]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", type=Path, help="folder of remp-scene/1 cases")
    ap.add_argument("--out", type=Path, default=Path("docs/bench/perception"))
    ap.add_argument("--segmenter", default="depth")
    ap.add_argument("--sam-timing-frames", type=int, default=0, help="also time SAM (random weights) on N frames")
    ap.add_argument("--limit", type=int, default=0, help="only the first N cases")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    cfg = with_overrides(Config(), {"perception": {"segmenter": args.segmenter}})
    seg = make_segmenter(args.segmenter, cfg.perception)
    files = sorted(args.cases.glob("*.json"))
    if args.limit:
        files = files[: args.limit]
    per_case, times, pos_err, ang_err, ious = [], [], [], [], []
    detected = total = extra = mis = refused = 0
    warm = False
    sam_frames = []
    for f in files:
        scene = load_scene(f)
        views = {}
        for state_name, state in (("start", None), ("goal", scene.goal_state)):
            frame, truth = render(scene, cfg, state)
            if not warm:
                perceive(frame, scene.workspace, cfg, seg)
                warm = True
            t = time.perf_counter()
            ps = perceive(frame, scene.workspace, cfg, seg)
            times.append(time.perf_counter() - t)
            rows = score_view(scene, truth, ps, cfg)
            views[state_name] = (ps, rows)
            if len(sam_frames) < args.sam_timing_frames:
                sam_frames.append((frame, scene.workspace))
            det = [r for r in rows if r[0] >= 0]
            detected += len(det)
            total += len(rows)
            extra += len(ps.objects) - len({r[0] for r in det})
            pos_err += [r[1] for r in det]
            ang_err += [r[2] for r in det]
            ious += [r[3] for r in det]
        (ps_s, rows_s), (ps_g, rows_g) = views["start"], views["goal"]
        note = ""
        case_mis = 0
        try:
            assoc = associate(ps_s.objects, ps_g.objects, ps_g.view.grid, cfg.perception)
            true_of_s = {r[0]: i for i, r in enumerate(rows_s) if r[0] >= 0}
            true_of_g = {r[0]: i for i, r in enumerate(rows_g) if r[0] >= 0}
            for m in assoc.matches:
                if true_of_s.get(m.start, -1) != true_of_g.get(m.goal, -2):
                    case_mis += 1
        except InputError as e:
            refused += 1
            case_mis = scene.n
            note = str(e)
        mis += case_mis
        errs = [r[1] for r in rows_s + rows_g if r[0] >= 0]
        per_case.append({"case": scene.name, "objects": scene.n,
                         "detected": sum(r[0] >= 0 for r in rows_s + rows_g), "of": 2 * scene.n,
                         "mis_associations": case_mis, "max_pos_err_mm": round(1000 * max(errs, default=np.nan), 2),
                         "max_ang_err_deg": round(float(np.degrees(max((r[2] for r in rows_s + rows_g if r[0] >= 0),
                                                                           default=np.nan))), 3),
                         "note": note})
        log.warning("%s: %s", scene.name, per_case[-1])
    pe, ae = np.array(pos_err) * 1000, np.degrees(np.array(ang_err))
    summary = {
        "segmenter": args.segmenter, "cases": len(files), "frames": len(times),
        "detection_rate": detected / total, "objects": total, "extra_detections": extra,
        "mis_associations": mis, "refused_cases": refused,
        "pos_err_mm": {"mean": float(pe.mean()), "p95": float(np.percentile(pe, 95)), "max": float(pe.max())},
        "ang_err_deg": {"mean": float(ae.mean()), "p95": float(np.percentile(ae, 95)), "max": float(ae.max())},
        "polygon_iou": {"mean": float(np.mean(ious)), "min": float(np.min(ious))},
        "time_per_frame_s": {"mean": float(np.mean(times)), "p95": float(np.percentile(times, 95)),
                             "max": float(np.max(times))},
        "machine": f"{platform.processor() or platform.machine()}, {len(__import__('os').sched_getaffinity(0))} cores, no GPU",
    }
    if sam_frames:
        sam = make_segmenter("sam", with_overrides(cfg, {"perception": {"segmenter": "sam"}}).perception)
        st = []
        for frame, ws in sam_frames:
            t = time.perf_counter()
            perceive(frame, ws, cfg, sam)
            st.append(time.perf_counter() - t)
        summary["sam_random_weights_time_per_frame_s"] = {"mean": float(np.mean(st)), "frames": len(st)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"results-{args.segmenter}.json").write_text(json.dumps({"summary": summary, "cases": per_case},
                                                                        indent=1), encoding="utf-8")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
