"""The percept-plan-act loop: look, plan, act, look again, until the table matches the goal.

Each step: move the camera over the table, grab a frame, perceive the objects, find
every known object in the view (its first-seen outline registered to the new
observation, so poses stay in one frame per object), compare with the goal (the
execution tolerance), plan from the observed state (objects within tolerance count as
at goal), execute one action, repeat.  The rest of a plan is kept while it is still
valid and reaches the goal from what is observed; otherwise the loop plans again.

The loop knows only the backend interfaces and the calibration in the config: the same
code runs the sim cell and the lab cell.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from shapely.geometry import Polygon

from remp_robot.backends.commands import Status
from remp_robot.backends.interfaces import Camera, Gripper, Robot
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.execution.executor import ActionExecutor, ActionReport
from remp_robot.backends.dryrun import DryRunGripper, DryRunRobot
from remp_robot.execution.survey import go_to_survey, grab_frame
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.pose_error import PoseError, goal_errors
from remp_robot.geometry.scene_rules import scene_rule_breaks
from remp_robot.loop.common import all_within, snap_to_goal, still_fits
from remp_robot.model.frame import Frame
from remp_robot.model.plan import Action, Plan
from remp_robot.model.robot import UR5E
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.perception.association import associate
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.pipeline import PerceivedScene, perceive
from remp_robot.perception.polygons import PerceivedObject, objects_from_labels
from remp_robot.perception.registration import register_object
from remp_robot.perception.segment import Segmenter, make_segmenter
from remp_robot.planning.api import PlanOptions, plan_scene

log = logging.getLogger(__name__)


class LoopError(InputError):
    """The loop cannot start: the goal and the table do not describe the same objects."""


@dataclass
class LoopStep:
    index: int
    frame: Frame
    perceived: PerceivedScene
    state: np.ndarray
    errors: dict[str, PoseError]
    timings_s: dict[str, float] = field(default_factory=dict)
    plan: Plan | None = None
    action: Action | None = None
    report: ActionReport | None = None
    scene: Scene | None = None  # the case the loop solves (perceived start and goal)


@dataclass
class LoopResult:
    scene: Scene | None
    steps: list[LoopStep] = field(default_factory=list)
    at_goal: bool = False
    stopped: str = ""
    replans: int = 0
    dry_run_commands: list[dict] = field(default_factory=list)

    @property
    def actions(self) -> int:
        return sum(1 for s in self.steps if s.action is not None)

    @property
    def success(self) -> bool:
        return self.at_goal

    def final_errors(self) -> dict[str, PoseError]:
        return self.steps[-1].errors if self.steps else {}

    def to_json(self) -> dict:
        return {
            "success": self.success,
            "actions": self.actions,
            "objects": {oid: {"position_error_m": e.position_m, "angle_error_rad": e.angle_rad}
                        for oid, e in self.final_errors().items()},
            "stopped": self.stopped,
            "replans": self.replans,
            "steps": len(self.steps),
        }


def goal_objects(view: OrthoView, segmenter: Segmenter, cfg: Config) -> list[PerceivedObject]:
    """The objects of a goal view (a goal photo's colour and height maps)."""
    seg = segmenter.segment(view)
    return objects_from_labels(view, seg.labels, seg.n, cfg.perception.polygon_tolerance_m)


def primitives_for(objs: Sequence[PerceivedObject], cfg: Config, declared: Scene | None) -> list[Primitive]:
    """Which perceived objects are pushed (``loop.push_rule``).

    ``scene``: as the case file declares (each perceived object takes the primitive of
    the declared object whose start footprint it overlaps most; this reads what an
    operator declares about the objects, never their poses for planning).
    """
    rule = cfg.loop.push_rule
    if rule == "scene":
        if declared is None:
            raise LoopError("loop.push_rule=scene needs a case file (--scene); use size, height, none or all")
        from remp_robot.geometry.footprint import place_vertices

        decl = [Polygon(place_vertices(o.polygon, o.start)) for o in declared.objects]
        out = []
        for o in objs:
            seen = Polygon(o.polygon)
            overlap = [seen.intersection(d).area for d in decl]
            out.append(declared.objects[int(np.argmax(overlap))].primitive)
        return out
    if rule == "size":
        return [Primitive.PUSH if o.area_m2 >= cfg.loop.push_min_area_m2 else Primitive.PICK_PLACE for o in objs]
    if rule == "height":
        return [Primitive.PUSH if o.height_m >= cfg.loop.push_min_height_m else Primitive.PICK_PLACE for o in objs]
    return [Primitive.PUSH if rule == "all" else Primitive.PICK_PLACE for _ in objs]


def scene_from_views(start: Sequence[PerceivedObject], goal: Sequence[PerceivedObject], goal_view: OrthoView,
                     workspace: Workspace, cfg: Config, declared: Scene | None, name: str) -> Scene:
    """The case the loop solves: start objects matched to goal objects (clear errors for
    a missing, extra or ambiguous object)."""
    assoc = associate(start, goal, goal_view.grid, cfg.perception)
    prims = primitives_for(start, cfg, declared)
    objs = []
    for i, o in enumerate(start):
        m = assoc.goal_of(i)
        objs.append(ObjectSpec(f"o{i}", np.asarray(o.polygon_local, float), float(o.height_m), prims[i],
                               np.asarray(o.pose, float), np.asarray(m.registration.pose, float), o.color,
                               label=f"seen as {o.color}"))
    scene = Scene(name, workspace, tuple(objs))
    breaks = scene_rule_breaks(scene)
    if breaks:
        raise LoopError(f"the perceived case is not a valid start/goal pair: {breaks[0]}")
    return scene


class _Stopped(Exception):
    """The arm could not do what the loop needs (a survey move failed): stop cleanly."""


class PerceptPlanActLoop:
    """Run the loop on one backend (robot, gripper, camera) towards ``goal_view``."""

    def __init__(self, robot: Robot, gripper: Gripper, camera: Camera, cfg: Config, goal_view: OrthoView,
                 workspace: Workspace, declared: Scene | None = None, seed: int = 0, name: str = "run",
                 progress: Callable[[LoopStep], None] | None = None,
                 on_step: Callable[[LoopStep], None] | None = None, dry_run: bool = False):
        """``dry_run``: look once from where the arm stands (no survey move), plan, and
        run the whole plan on a recording robot and gripper (nothing moves); the
        commands are in ``LoopResult.dry_run_commands``."""
        self.robot, self.gripper, self.camera = robot, gripper, camera
        self.dry_run = dry_run
        self.cfg = cfg
        self.goal_view = goal_view
        self.workspace = workspace
        self.declared = declared
        self.seed = seed
        self.name = name
        self.progress = progress
        self.on_step = on_step  # e.g. the session recorder
        self.segmenter = make_segmenter(cfg.perception.segmenter, cfg.perception)

    def _look(self) -> tuple[Frame, PerceivedScene, float]:
        tic = time.perf_counter()
        if not self.dry_run:
            res = go_to_survey(self.robot, self.cfg, self.workspace)
            if not res.ok:
                raise _Stopped(f"survey move: {res.status.value}: {res.message}")
        frame = grab_frame(self.camera, self.robot, self.cfg)
        return frame, perceive(frame, self.workspace, self.cfg, self.segmenter), time.perf_counter() - tic

    def _observe(self, known: list[PerceivedObject], seen: PerceivedScene, expected: np.ndarray) -> np.ndarray:
        """Poses of the known objects (in their first-seen frames) in a new view.

        Each match is registered again with the pose the object is expected at as the
        prior, so a nearly symmetric footprint keeps its orientation from step to step
        instead of flipping to the equivalent the outline's noise favours."""
        try:
            assoc = associate(known, list(seen.objects), seen.view.grid, self.cfg.perception)
        except InputError as e:
            raise LoopError(f"lost track of the objects: {e}") from None
        poses = []
        for i, o in enumerate(known):
            m = assoc.goal_of(i)
            reg = register_object(o.polygon_local, seen.objects[m.goal], seen.view.grid, prior=expected[i],
                                  step_rad=self.cfg.perception.registration_step_rad)
            poses.append(reg.pose)
        return np.array(poses, dtype=float)

    def run(self) -> LoopResult:
        try:
            return self._run()
        except _Stopped as e:
            result = self._partial or LoopResult(None)
            result.stopped = str(e)
            return result

    def _dry_run(self, result: LoopResult, scene: Scene, plan: Plan) -> LoopResult:
        """Every command of ``plan``, in order, as the executor would send them."""
        state = self.robot.state()
        robot = DryRunRobot(tuple(state.q), tuple(state.tcp_pose_in_base), fk=UR5E.with_tool(self.cfg.cell.tcp_length_m).fk_tcp)
        gripper = DryRunGripper()
        robot.connect()
        gripper.connect()
        executor = ActionExecutor(robot, gripper, scene, self.cfg)
        for k, action in enumerate(plan.actions):
            report = executor.execute(action, k)
            result.dry_run_commands.extend(cmd for cmd, _ in report.commands)
        result.stopped = f"dry run: {plan.n_actions} planned actions shown as commands, nothing moved"
        return result

    def _run(self) -> LoopResult:
        cfg = self.cfg
        self._partial = None
        frame, seen, t_look = self._look()
        goal = goal_objects(self.goal_view, self.segmenter, cfg)
        scene = scene_from_views(list(seen.objects), goal, self.goal_view, self.workspace, cfg, self.declared,
                                 self.name)
        known = list(seen.objects)
        executor = ActionExecutor(self.robot, self.gripper, scene, cfg)
        result = LoopResult(scene)
        self._partial = result
        state = expected = scene.start_state
        pending: list[Action] = []
        model = CollisionModel(scene, Rules.formats())
        for k in range(cfg.planning.max_actions + 1):
            if k > 0:
                frame, seen, t_look = self._look()
                state = self._observe(known, seen, expected)
            errors = goal_errors(scene, state)
            step = LoopStep(k, frame, seen, state, errors, {"look_s": t_look, **seen.timings_s}, scene=scene)
            result.steps.append(step)
            if all_within(errors, cfg):
                result.at_goal = True
                self._emit(step)
                break
            if k == cfg.planning.max_actions:
                result.stopped = f"not at goal after {cfg.planning.max_actions} actions"
                self._emit(step)
                break
            plan_state = snap_to_goal(scene, state, errors, cfg)
            if model.state_conflicts(plan_state):
                result.stopped = "the observed state has overlapping objects (perception error?)"
                self._emit(step)
                break
            here = scene.with_start(plan_state)
            pending = still_fits(here, pending, cfg)
            if not pending:
                tic = time.perf_counter()
                opts = PlanOptions(seed=self.seed + result.replans, max_actions=cfg.planning.max_actions - k)
                step.plan = plan_scene(here, cfg.loop.planner, cfg, opts)
                step.timings_s["plan_s"] = time.perf_counter() - tic
                result.replans += 1
                pending = list(step.plan.actions)
                if not pending:
                    result.stopped = "the planner found no action from the observed state"
                    self._emit(step)
                    break
                if self.dry_run:
                    self._emit(step)
                    return self._dry_run(result, scene, step.plan)
            step.action = pending.pop(0)
            expected = state.copy()
            expected[scene.index(step.action.object_id)] = step.action.end
            tic = time.perf_counter()
            step.report = executor.execute(step.action, k)
            step.timings_s["act_s"] = time.perf_counter() - tic
            self._emit(step)
            if not step.report.ok:
                pending = []
                if step.report.status not in (Status.NO_GRIP, Status.GRIP_LOST):
                    result.stopped = f"action {k} failed: {step.report.message}"
                    break
        if result.actions:
            home = executor.go_home()
            if not home.ok:
                result.stopped = result.stopped or f"return home: {home.status.value}: {home.message}"
        return result

    def _emit(self, step: LoopStep) -> None:
        if self.on_step:
            self.on_step(step)
        if self.progress:
            self.progress(step)
