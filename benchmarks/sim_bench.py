"""Execute planner plans of benchmark cases in the PyBullet cell (issue 4's benchmark).

For every case: plan with the chosen planner and seed (or read plans from a folder),
execute the plan in sim from the case's start, and record per case: whether every
action succeeded, the final pose error of every object against its goal, the simulated
robot time and the motion-time model's prediction.  Every case is a row, failures too.

    .venv/bin/python benchmarks/sim_bench.py /work/shared/benchmarks/paper40 --planner hbfs \
        --seed 0 --out docs/bench/sim
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from remp_robot.bench.runner import collect_cases
from remp_robot.config import Config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.loop.truth import execute_plan
from remp_robot.model.io import plan_to_dict, read_plan, write_json
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.costs import RobotTimeModel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--planner", default="hbfs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plans", type=Path, help="read <case>.plan.json from here instead of planning")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    cfg = Config()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "plans").mkdir(exist_ok=True)
    rows = []
    for case in collect_cases([Path(c) for c in args.cases]):
        scene = case.scene
        if args.plans:
            plan = read_plan(args.plans / f"{scene.name}.plan.json")
        else:
            plan = plan_scene(scene, args.planner, cfg, PlanOptions(seed=args.seed, workers=args.workers))
            write_json(args.out / "plans" / f"{scene.name}.plan.json", plan_to_dict(plan))
        verdict = check_plan(scene, plan)
        row = {"case": scene.name, "planner": args.planner, "seed": args.seed, "solved": plan.solved,
               "plan_valid": verdict.valid, "actions": plan.n_actions}
        tic = time.perf_counter()
        run = execute_plan(scene, plan, cfg)
        errs = list(run.errors.values())
        row.update(
            all_actions_ok=run.all_actions_ok,
            actions_ok=sum(a.report.ok for a in run.actions),
            failed=";".join(f"{a.report.index}:{a.report.status.value}" for a in run.actions if not a.report.ok),
            at_goal=run.at_goal,
            success=run.success,
            pos_err_mean_mm=round(1e3 * float(np.mean([e.position_m for e in errs])), 3),
            pos_err_max_mm=round(1e3 * float(np.max([e.position_m for e in errs])), 3),
            ang_err_mean_deg=round(math.degrees(float(np.mean([e.angle_rad for e in errs]))), 3),
            ang_err_max_deg=round(math.degrees(float(np.max([e.angle_rad for e in errs]))), 3),
            robot_time_sim_s=round(run.robot_time_s, 2),
            robot_time_model_s=round(RobotTimeModel(scene, cfg.robot_time).plan_time(plan.actions), 2),
            action_err_max_mm=round(1e3 * max((a.final_error.position_m for a in run.actions), default=0.0), 3),
            action_err_max_deg=round(math.degrees(max((a.final_error.angle_rad for a in run.actions), default=0.0)), 3),
            wall_s=round(time.perf_counter() - tic, 2),
        )
        rows.append(row)
        (args.out / "errors").mkdir(exist_ok=True)
        write_json(args.out / "errors" / f"{scene.name}.json",
                   {oid: {"position_m": e.position_m, "angle_rad": e.angle_rad} for oid, e in run.errors.items()})
        print(json.dumps(row), flush=True)
    with open(args.out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / "machine.txt").write_text(f"{platform.platform()} python {platform.python_version()}\n")


if __name__ == "__main__":
    main()
