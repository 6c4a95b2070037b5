"""Executing plans in the sim cell, with the simulator's true state (no perception).

``execute_plan``: run a given plan's actions in order.  ``plan_and_execute``: the loop
engine with :class:`TruthObserver` (the perception-free loop).  Robot time is simulated time.
"""
from __future__ import annotations

import contextlib

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from shapely.geometry import Polygon

from remp_robot.backends.cell import Cell, make_cell, true_world
from remp_robot.config import Config
from remp_robot.execution.executor import ActionExecutor, ActionReport
from remp_robot.geometry.pose_error import PoseError, goal_errors, pose_error
from remp_robot.loop.engine import Observation, all_within, planner_for, run_loop
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions, run_settings

@dataclass
class ExecutedAction:
    report: ActionReport
    action: Action
    final_error: PoseError  # the object's pose after the action against the action's target
    plan_time_s: float = 0.0
    state: np.ndarray | None = None  # every object's true pose after the action (scene order)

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


class _Measured:
    """The executor, each action's object then measured against its target (truth)."""

    def __init__(self, cell, scene: Scene, cfg: Config, progress):
        self.world, self.scene, self.progress = true_world(cell), scene, progress
        self.executor = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        self.done: list[ExecutedAction] = []

    def execute(self, action: Action, index: int) -> ActionReport:
        report = self.executor.execute(action, index)
        i = self.scene.index(action.object_id)
        c = np.array(Polygon(self.scene.objects[i].polygon).centroid.coords[0])
        state = self.world.state()
        self.done.append(ExecutedAction(report, action, pose_error(c, state[i], action.end), state=state))
        if self.progress:
            self.progress(self.done[-1])
        return report

    def go_home(self):
        return self.executor.go_home()


def _in_sim(scene: Scene, cfg: Config, gui: bool, progress, body, watch=None) -> SimRun:
    """``body(cell, measured) -> (stopped, replans)`` in a fresh sim cell; the run's report.
    ``watch(cell)``: a context manager held while the body runs (the live view's arm frames)."""
    with make_cell("sim", cfg, scene=scene, gui=gui, seed=cfg.seed) as cell:
        measured = _Measured(cell, scene, cfg, progress)
        t0, world = measured.world.time_s, measured.world
        with watch(cell) if watch is not None else contextlib.nullcontext():
            stopped, replans = body(cell, measured)
        run = SimRun(scene.name, measured.done, goal_errors(scene, world.state()), world.time_s - t0,
                     stopped=stopped, replans=replans)
    run.at_goal = all_within(run.errors, cfg)
    return run


def execute_plan(scene: Scene, plan: Plan, cfg: Config, gui: bool = False,
                 progress: Callable[[ExecutedAction], None] | None = None, watch=None) -> SimRun:
    """Execute ``plan`` from the scene's start; stop at the first failed action."""
    def body(cell, measured):
        for k, action in enumerate(plan.actions):
            report = measured.execute(action, k)
            if not report.ok:
                return f"action {k} failed: {report.message}", 0
        if cfg.robot_time.return_home and plan.actions:
            measured.go_home()
        return "", 0

    return _in_sim(scene, cfg, gui, progress, body, watch)


class TruthObserver:
    """The loop's observer in the sim without a camera: the simulator's true poses."""

    def __init__(self, cell: Cell, scene: Scene):
        self.world, self.scene = true_world(cell), scene

    def start(self) -> tuple[Scene, Observation]:
        return self.scene, Observation(self.world.state())

    def observe(self, index: int, expected: np.ndarray) -> Observation:
        return Observation(self.world.state())


def plan_and_execute(scene: Scene, planner: str, cfg: Config, options: PlanOptions, gui: bool = False,
                     progress: Callable[[ExecutedAction], None] | None = None, watch=None,
                     on_phase=None) -> SimRun:
    """The loop (:func:`~remp_robot.loop.engine.run_loop`) on the simulator's true state:
    plan, execute, read the true state back, keep the rest of the plan while it still
    fits, until every object is within tolerance of its goal."""
    max_actions = run_settings(options, cfg).max_actions
    plan = planner_for(cfg, planner, options)
    result = None

    def body(cell, measured):
        nonlocal result
        result = run_loop(TruthObserver(cell, scene), lambda _: measured, plan, cfg, seed=options.seed,
                          max_actions=max_actions, on_phase=on_phase)
        return result.stopped, result.replans

    run = _in_sim(scene, cfg, gui, progress, body, watch)
    for step, done in zip((s for s in result.steps if s.report is not None), run.actions):
        done.plan_time_s = step.timings_s.get("plan_s", 0.0)
    run.plan_time_s = sum(s.timings_s.get("plan_s", 0.0) for s in result.steps)
    return run
