"""The closed loop with perception on benchmark cases, in the sim cell (issue 5's benchmark).

For every case: render the goal state, keep only its top-down view (the goal photo),
start the sim at the case's start and run the loop engine with the camera towards that view.
Scored with the simulator's truth (``trace``: the actions, ``*`` where the loop planned again;
``at_goal_iou``: the formats' at-goal rule, IoU >= 0.99, on the true footprints): completion (every object within the execution
tolerance of its true goal), actions, final errors.  Every case is a row; a loop that
refuses to start or raises is a row with the error.

    .venv/bin/python benchmarks/loop_bench.py /work/shared/benchmarks/paper40 --planner hbfs --out docs/bench/loop
"""
from __future__ import annotations

import argparse
import json
import math
import time
import traceback
from pathlib import Path

import numpy as np

from remp_robot.backends.cell import make_cell
from remp_robot.bench.runner import collect_cases
from remp_robot.config import load_config
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.pose_error import goal_errors
from remp_robot.loop.engine import all_within
from remp_robot.loop.observe import run_on_cell, sim_goal_view


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--planner", default="hbfs")
    ap.add_argument("--budget", type=float, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. sim.appearance=thin_printed (repeatable)")
    args = ap.parse_args()
    flags = [f"loop.planner={args.planner}", f"planning.workers={args.workers}", f"seed={args.seed}", *args.set]
    if args.budget is not None:
        flags.append(f"planning.budget_s={args.budget}")
    cfg = load_config(None, flags)
    args.out.mkdir(parents=True, exist_ok=True)
    rows_path = args.out / "rows.jsonl"
    with open(rows_path, "w") as rows:
        for case in collect_cases([Path(c) for c in args.cases]):
            scene = case.scene
            row = {"case": scene.name, "planner": args.planner, "seed": args.seed}
            tic = time.perf_counter()
            try:
                goal_view = sim_goal_view(scene, cfg, args.seed + 1)[1].view
                with make_cell("sim", cfg, scene=scene, seed=args.seed) as cell:
                    result = run_on_cell(cell, cfg, goal_view, declared=scene, name=scene.name, seed=args.seed)
                    final = cell.world.state()
                    truth = goal_errors(scene, final)
                errs = list(truth.values())
                worst = max(truth, key=lambda oid: truth[oid].angle_rad / cfg.execution.angle_tolerance_rad
                            + truth[oid].position_m / cfg.execution.position_tolerance_m)
                seen = None  # the loop numbers objects as it sees them: its object with the nearest goal
                if result.scene is not None and result.steps:
                    goal = scene.objects[scene.index(worst)].goal[:2]
                    mine = min(result.scene.objects, key=lambda o: float(np.hypot(*(o.goal[:2] - goal))))
                    seen = result.final_errors().get(mine.id)
                perceive_s = [s.timings_s.get("total", 0.0) for s in result.steps]
                row.update(
                    success=all_within(truth, cfg), loop_says_at_goal=result.at_goal, actions=result.actions,
                    at_goal_iou=bool(CollisionModel(scene, Rules.formats()).at_goal_mask(final).all()),
                    failed_actions=sum(1 for s in result.steps if s.report is not None and not s.report.ok),
                    replans=result.replans, stopped=result.stopped,
                    pos_err_mean_mm=round(1e3 * float(np.mean([e.position_m for e in errs])), 3),
                    pos_err_max_mm=round(1e3 * float(np.max([e.position_m for e in errs])), 3),
                    ang_err_max_deg=round(math.degrees(float(np.max([e.angle_rad for e in errs]))), 3),
                    perceive_mean_s=round(float(np.mean(perceive_s)), 3), error="",
                    # the worst object (by its share of the tolerance), in truth and as the last look saw it
                    worst_object=worst, worst_true_mm_deg=[round(1e3 * truth[worst].position_m, 3),
                                                           round(math.degrees(truth[worst].angle_rad), 3)],
                    worst_seen_mm_deg=None if seen is None else [round(1e3 * seen.position_m, 3),
                                                                 round(math.degrees(seen.angle_rad), 3)],
                    trace=" ".join(f"{s.report.object_id}:{'push' if s.report.primitive == 'push' else 'pick'}{'' if s.report.ok else '!' + s.report.status.value}"
                                   + ("*" if s.plan is not None else "") for s in result.steps if s.report is not None))
            except Exception as e:  # a row, never a missing case
                row.update(success=False, error=f"{type(e).__name__}: {e}".splitlines()[0][:300])
                traceback.print_exc()
            row["wall_s"] = round(time.perf_counter() - tic, 1)
            rows.write(json.dumps(row) + "\n")
            rows.flush()
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
