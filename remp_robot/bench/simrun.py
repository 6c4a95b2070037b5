"""``bench sim``: open-loop plans executed in the PyBullet cell, scored by the sim's truth.

Per case and seed: the plan (the planner in a bounded child, as ``bench plan`` does,
or ``<case>.plan.json`` from ``--plans DIR``), checked, then executed from the case's
start in the sim cell in a bounded child of its own (stopping at the first failed
action).  A row: whether every action succeeded and every object ended within the
execution tolerance, the final errors, the simulated robot time against the
motion-time model's prediction.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from remp_robot.bench.isolation import call_isolated
from remp_robot.bench.rows import Status
from remp_robot.bench.sweep import Outcome, Task, crash_figures, failure, one_line
from remp_robot.config import Config


@dataclass(frozen=True)
class SimSpec:
    cfg: Config
    out: Path
    plans: Path | None = None
    plan_timeout_s: float = 400.0
    timeout_s: float = 600.0


def settings(spec: SimSpec) -> dict[str, Any]:
    return {"bench": "sim", "plans": str(spec.plans) if spec.plans else None, "timeout_s": spec.timeout_s,
            "budget_s": spec.cfg.planning.budget_s, "config": spec.cfg.model_dump(mode="json")}


def plan_case(scene, planner: str, cfg: Config, seed: int, workers: int | None) -> dict:
    from remp_robot.model.io import plan_to_dict
    from remp_robot.planning.api import PlanOptions, plan_scene

    return plan_to_dict(plan_scene(scene, planner, cfg, PlanOptions(seed=seed, workers=workers)))


def execute(scene, plan_doc: dict, cfg: Config) -> dict[str, Any]:
    """Execute the plan in the sim; the figures of :class:`~remp_robot.bench.rows.SimFigures`."""
    import numpy as np

    from remp_robot.geometry.plan_check import check_plan
    from remp_robot.loop.truth import execute_plan
    from remp_robot.model.io import plan_from_dict
    from remp_robot.planning.costs import RobotTimeModel

    plan = plan_from_dict(plan_doc, scene.name)
    verdict = check_plan(scene, plan)
    t0 = time.perf_counter()
    run = execute_plan(scene, plan, cfg)
    errs = list(run.errors.values())
    return {
        "plan_valid": verdict.valid, "actions": plan.n_actions, "actions_ok": sum(a.report.ok for a in run.actions),
        "failed_actions": ";".join(f"{a.report.index}:{a.report.status.value}" for a in run.actions
                                   if not a.report.ok),
        "at_goal": run.at_goal, "success": run.success,
        "mean_position_error_m": round(float(np.mean([e.position_m for e in errs])), 6),
        "worst_position_error_m": round(float(np.max([e.position_m for e in errs])), 6),
        "mean_angle_error_rad": round(float(np.mean([e.angle_rad for e in errs])), 6),
        "worst_angle_error_rad": round(float(np.max([e.angle_rad for e in errs])), 6),
        "robot_time_s": round(run.robot_time_s, 2),
        "robot_time_model_s": round(RobotTimeModel(scene, cfg.robot_time).plan_time(plan.actions), 2),
        "exec_s": time.perf_counter() - t0,
    }


def run(task: Task, spec: SimSpec) -> Outcome:
    from remp_robot.model.io import read_json, write_json

    t0 = time.monotonic()
    scene = task.case.scene
    figures = crash_figures("sim", task)
    if spec.plans is not None:
        path = spec.plans / f"{task.case.name}.plan.json"
        try:
            doc = read_json(path, ValueError)
        except (OSError, ValueError) as e:
            return Outcome(Status.CRASHED, figures, one_line(f"no plan at {path}: {e}"))
    else:
        res = call_isolated(plan_case, (scene, task.planner, spec.cfg, task.seed, None), spec.plan_timeout_s,
                            task.start)
        if bad := failure(res, spec.plan_timeout_s):
            figures["wall_s"] = round(time.monotonic() - t0, 2)
            return Outcome(bad[0], figures, "plan: " + bad[1])
        doc = res.message[1]
        write_json(spec.out / "plans" / task.planner / f"{task.case.name}.s{task.seed}.plan.json", doc)
    res = call_isolated(execute, (scene, doc, spec.cfg), spec.timeout_s, task.start)
    figures["wall_s"] = round(time.monotonic() - t0, 2)
    if bad := failure(res, spec.timeout_s):
        return Outcome(bad[0], figures, "execution: " + bad[1])
    got = dict(res.message[1])
    success = got.pop("success")
    got.pop("exec_s")
    figures.update(got)
    if res.left_behind:
        return Outcome(Status.CRASHED, figures, f"left {res.left_behind} behind")
    if success:
        return Outcome(Status.SOLVED, figures)
    why = f"failed actions {got['failed_actions']}" if got["failed_actions"] else "not every object at its goal"
    return Outcome(Status.UNSOLVED, figures, why)
