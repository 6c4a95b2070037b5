"""Executing plans in the sim cell, with the simulator's true state (no perception).

``execute_plan``: run a given plan's actions in order.  ``plan_and_execute``: plan from
the true state, execute the first action, read the true state back and plan again,
until every object is within the execution tolerance of its goal (the perception-free
loop).  Robot time is simulated time.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from shapely.geometry import Polygon

from remp_robot.backends.commands import Status
from remp_robot.backends.cell import make_cell
from remp_robot.config import Config
from remp_robot.execution.executor import ActionExecutor, ActionReport
from remp_robot.geometry.pose_error import PoseError, goal_errors, pose_error
from remp_robot.loop.common import all_within, snap_to_goal, still_fits
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions, plan_scene

log = logging.getLogger(__name__)


@dataclass
class ExecutedAction:
    report: ActionReport
    action: Action
    final_error: PoseError  # the object's pose after the action against the action's target
    plan_time_s: float = 0.0

    def to_dict(self) -> dict:
        d = self.report.to_dict()
        d.update(position_error_m=self.final_error.position_m, angle_error_rad=self.final_error.angle_rad,
                 plan_time_s=self.plan_time_s, path=np.asarray(self.action.path).tolist())
        return d


@dataclass
class SimRun:
    scene: str
    actions: list[ExecutedAction] = field(default_factory=list)
    errors: dict[str, PoseError] = field(default_factory=dict)
    robot_time_s: float = 0.0
    plan_time_s: float = 0.0
    at_goal: bool = False
    stopped: str = ""
    replans: int = 0

    @property
    def all_actions_ok(self) -> bool:
        return all(a.report.ok for a in self.actions)

    @property
    def success(self) -> bool:
        return self.at_goal and self.all_actions_ok

    def to_dict(self) -> dict:
        return {
            "success": self.success,
            "actions_executed": len(self.actions),
            "robot_time_s": round(self.robot_time_s, 3),
            "plan_time_s": round(self.plan_time_s, 3),
            "at_goal": self.at_goal,
            "stopped": self.stopped,
            "replans": self.replans,
            "objects": {oid: {"position_error_m": e.position_m, "angle_error_rad": e.angle_rad}
                        for oid, e in self.errors.items()},
            "action_reports": [a.to_dict() for a in self.actions],
        }


def _run_one(cell, executor: ActionExecutor, scene: Scene, action: Action, index: int) -> ExecutedAction:
    report = executor.execute(action, index)
    i = scene.index(action.object_id)
    c = np.array(Polygon(scene.objects[i].polygon).centroid.coords[0])
    pose = cell.world.state()[i]
    return ExecutedAction(report, action, pose_error(c, pose, action.end))


def execute_plan(scene: Scene, plan: Plan, cfg: Config, gui: bool = False,
                 progress: Callable[[ExecutedAction], None] | None = None) -> SimRun:
    """Execute ``plan`` from the scene's start; stop at the first failed action."""
    run = SimRun(scene.name)
    with make_cell("sim", cfg, scene=scene, gui=gui, seed=cfg.seed) as cell:
        executor = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        t0 = cell.world.time_s
        for k, action in enumerate(plan.actions):
            done = _run_one(cell, executor, scene, action, k)
            run.actions.append(done)
            if progress:
                progress(done)
            if not done.report.ok:
                run.stopped = f"action {k} failed: {done.report.message}"
                break
        if run.all_actions_ok and cfg.robot_time.return_home and plan.actions:
            executor.go_home()
        run.robot_time_s = cell.world.time_s - t0
        run.errors = goal_errors(scene, cell.world.state())
    run.at_goal = all_within(run.errors, cfg)
    return run


def plan_and_execute(scene: Scene, planner: str, cfg: Config, options: PlanOptions, gui: bool = False,
                     progress: Callable[[ExecutedAction], None] | None = None) -> SimRun:
    """Plan from the true state, execute, read the true state back; keep the rest of the
    plan while it is still valid and reaches the goal from the state as it is, else plan
    again from there, until every object is within tolerance of its goal."""
    run = SimRun(scene.name)
    max_actions = cfg.planning.max_actions if options.max_actions is None else options.max_actions
    pending: list[Action] = []
    with make_cell("sim", cfg, scene=scene, gui=gui, seed=cfg.seed) as cell:
        executor = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        t0 = cell.world.time_s
        replans = 0
        for k in range(max_actions + 1):
            state = cell.world.state()
            run.errors = goal_errors(scene, state)
            if all_within(run.errors, cfg):
                break
            if k == max_actions:
                run.stopped = f"not at goal after {max_actions} actions"
                break
            here = scene.with_start(snap_to_goal(scene, state, run.errors, cfg))
            pending = still_fits(here, pending, cfg)
            dt = 0.0
            if not pending:
                tic = time.perf_counter()
                opts = PlanOptions(seed=options.seed + replans, workers=options.workers, budget_s=options.budget_s,
                                   mode=options.mode, max_actions=max_actions - k, time_limit_s=options.time_limit_s)
                plan = plan_scene(here, planner, cfg, opts)
                replans += 1
                dt = time.perf_counter() - tic
                run.plan_time_s += dt
                pending = list(plan.actions)
                if not pending:
                    run.stopped = "the planner found no action from the observed state"
                    break
            done = _run_one(cell, executor, scene, pending.pop(0), k)
            done.plan_time_s = dt
            run.actions.append(done)
            if progress:
                progress(done)
            if not done.report.ok:
                pending = []
                if done.report.status not in (Status.NO_GRIP, Status.GRIP_LOST):
                    run.stopped = f"action {k} failed: {done.report.message}"
                    break
        if run.actions and cfg.robot_time.return_home:
            executor.go_home()
        run.robot_time_s = cell.world.time_s - t0
        run.errors = goal_errors(scene, cell.world.state())
        run.replans = replans
    run.at_goal = all_within(run.errors, cfg)
    return run
