"""Needless moves merged away from stored plans (planning/refine.py), with the validator's verdict.

For every ``CASE.plan.json`` (or ``CASE.sN.json``) under PLAN_DIR whose case is in
SCENE_DIR and that is solved: run ``drop_needless_moves`` on its actions, check the
result with the project's validator, and print the actions before and after against
the lower bound, the CPU time it took, and the verdict; totals at the end.

    .venv/bin/python benchmarks/merge_stored_plans.py ../shared/benchmarks/paper40 docs/bench/sim/plans
"""
from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

from remp_robot.config import Config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import read_plan
from remp_robot.model.plan import Plan
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.lower_bound import dependency_graph
from remp_robot.planning.refine import drop_needless_moves


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", type=Path, help="folder of remp-scene/1 cases")
    ap.add_argument("plans", type=Path, help="folder of remp-plan/1 plans")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = Config()
    before = after = bound = 0
    invalid = 0
    for path in sorted(args.plans.glob("*.json")):
        name = re.sub(r"(\.plan|\.s\d+)$", "", path.stem)
        case = args.scenes / f"{name}.json"
        if not case.exists():
            continue
        scene = load_scene(case)
        plan = read_plan(path)
        if not plan.solved:
            continue
        t0 = time.process_time()
        merged = drop_needless_moves(PlanningContext(scene, cfg), scene, list(plan.actions), args.seed)
        cpu = time.process_time() - t0
        verdict = check_plan(scene, Plan(scene=scene.name, planner=plan.planner, solved=True, actions=merged,
                                         plan_time_s=0.0, robot_time_s=0.0))
        lb = dependency_graph(scene, scene.start_state).lower_bound
        before, after, bound = before + plan.n_actions, after + len(merged), bound + lb
        invalid += not (verdict.valid and verdict.reached_goal)
        print(f"{path.name:24s} bound {lb:2d}  {plan.n_actions:2d} -> {len(merged):2d}  {cpu:5.2f} CPU s  "
              f"valid={verdict.valid} reached_goal={verdict.reached_goal}", flush=True)
    if bound:
        print(f"total: {before} -> {after} actions, bound {bound}: {before / bound:.3f} -> {after / bound:.3f} x; "
              f"{invalid} invalid")
    return 1 if invalid else 0


if __name__ == "__main__":
    raise SystemExit(main())
