"""The receding-horizon loop, written once: observe, compare, plan when needed, act, repeat.

Each step (:func:`run_loop`)::

    observe -> errors against the goal -> done? -> snap what is within tolerance onto its
    goal -> does the rest of the plan still fit? (else plan, with the step's seed) ->
    execute one action -> a lost or missed grip means planning again (the executor puts
    the cups elsewhere after a seal that failed), another failure stops; so does the
    ``max_grasp_failures``-th failed grip in a row on one object

Every loop of the project is this function with an observer and an executor:

- ``run`` / ``demo`` / ``bench loop``: :class:`~remp_robot.loop.observe.CameraObserver`
  (survey, grab, perceive, track) and the :class:`~remp_robot.execution.executor.ActionExecutor`
  on a cell;
- ``sim --planner``: :class:`~remp_robot.loop.truth.TruthObserver` (the simulator's true state);
- ``replay``: the camera observer on recorded frames and the recorded results
  (:mod:`remp_robot.session.replay`), the steps diffed against the recording.

Each step goes, with the seed its plan was made with, to every ``on_step`` callback (the
session recorder, a progress line, the replay's differ).  The rules the step applies
(:func:`all_within`, :func:`snap_to_goal`, the kept-plan rule :func:`still_fits`) are here too.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Protocol

import numpy as np

from remp_robot.backends.commands import CommandResult, Status
from remp_robot.config import Config
from remp_robot.execution.executor import GRASPS_PER_OBJECT, ActionReport
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.pose_error import PoseError, goal_errors
from remp_robot.model.frame import Frame
from remp_robot.model.plan import Action, Plan
from remp_robot.model.pose import angle_diff, pose_distance
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions, plan_scene, run_settings

log = logging.getLogger(__name__)

GRIP_FAILURES = (Status.NO_GRIP, Status.GRIP_LOST)  # plan again from what is seen; anything else stops
# failed grips in a row on one object before the loop gives up on it: one try on each of
# the distinct grasps the executor moves to after a seal that failed
MAX_GRASP_FAILURES = GRASPS_PER_OBJECT


# --- when the table counts as done, the state to plan from, the kept-plan rule ------------------
def _tolerance(cfg: Config, fraction: float = 1.0) -> tuple[float, float]:
    return fraction * cfg.execution.position_tolerance_m, fraction * cfg.execution.angle_tolerance_rad


def all_within(errors: dict[str, PoseError], cfg: Config, fraction: float = 1.0) -> bool:
    """Every object within ``fraction`` of the execution tolerance of its goal."""
    tol_m, tol_rad = _tolerance(cfg, fraction)
    return all(e.within(tol_m, tol_rad) for e in errors.values())


def snap_to_goal(scene: Scene, state: np.ndarray, errors: dict[str, PoseError], cfg: Config,
                 fraction: float = 1.0, model: CollisionModel | None = None) -> np.ndarray:
    """The state to plan from: objects within ``fraction`` of the execution tolerance of
    their goal (the settled ones) are put exactly on it, so the planner (whose at-goal
    test is IoU >= 0.99, sub-millimetre for small objects) does not spend actions
    polishing what the robot cannot improve.  An object is left where it is if snapping
    it would touch another object.  ``model``: the scene's format-rule model, if the
    caller holds one."""
    tol_m, tol_rad = _tolerance(cfg, fraction)
    model = CollisionModel(scene, Rules.formats()) if model is None else model
    out = np.array(state, dtype=float, copy=True)
    for i, o in enumerate(scene.objects):
        if errors[o.id].within(tol_m, tol_rad):
            trial = out.copy()
            trial[i] = model.nearest_goal(i, out[i])
            if not any(i in pair for pair in model.state_conflicts(trial)):
                out = trial
    return out


def onto_the_table(scene: Scene, state: np.ndarray, cfg: Config, model: CollisionModel | None = None
                   ) -> np.ndarray:
    """The state to plan from, with each object seen over the table's edge by no more than
    the position tolerance moved in by its overhang: a push that ends at the edge can stop a
    millimetre or two beyond it (execution and perception error), and the planner takes no
    start off the table.  An object farther out, or one that moving in would make touch
    another, is left where it is seen (``model`` as for :func:`snap_to_goal`)."""
    model = CollisionModel(scene, Rules.formats()) if model is None else model
    out = np.array(state, dtype=float, copy=True)
    size = np.array([model.width, model.depth])
    for i in range(scene.n):
        v = place_vertices(model.local[i], out[i])
        shift = np.maximum(0.0, -v.min(axis=0)) - np.maximum(0.0, v.max(axis=0) - size)
        if not shift.any() or float(np.hypot(*shift)) > cfg.execution.position_tolerance_m:
            continue
        trial = out.copy()
        trial[i, :2] += shift
        if not any(i in pair for pair in model.state_conflicts(trial)):
            out = trial
    return out


def describe_conflict(scene: Scene, pair: tuple[int, int]) -> str:
    """A conflict of :meth:`CollisionModel.state_conflicts` in words."""
    i, j = pair
    if j < 0:
        return f"{_describe(scene, scene.objects[i].id)} lies over the table's edge"
    return f"{_describe(scene, scene.objects[i].id)} and {_describe(scene, scene.objects[j].id)} overlap"


def still_fits(here: Scene, pending: list[Action], cfg: Config) -> list[Action]:
    """The rest of a plan, if it still fits the state ``here`` starts in; else ``[]``.

    Each object's first remaining action starts where the plan predicted the object to
    be.  If the object is within the execution tolerance of that pose (the drift is
    execution or perception noise), the action now starts from where the object is;
    then the whole rest must be valid and reach the goal.  An object further off, or a
    rest that no longer works, means planning again.
    """
    if not pending:
        return []
    tol_m, tol_rad = _tolerance(cfg)
    index = {oid: i for i, oid in enumerate(here.ids)}
    state = here.start_state
    rebased: list[Action] = []
    seen: set[str] = set()
    for a in pending:
        if a.object_id not in seen:
            seen.add(a.object_id)
            here_pose = state[index[a.object_id]]
            d, turn = pose_distance(a.path[0], here_pose)
            if d > tol_m or turn > tol_rad:
                log.info("re-planning: %s is %.1f mm / %.1f deg from where the plan expects it",
                         a.object_id, d * 1e3, math.degrees(turn))
                return []
            path = np.array(a.path, dtype=float, copy=True)
            path[0, :2] = here_pose[:2]
            path[0, 2] = path[0, 2] + float(angle_diff(path[0, 2], here_pose[2]))
            a = Action(a.object_id, a.primitive, path, a.cost, a.extra)
        rebased.append(a)
    verdict = check_plan(here, Plan(here.name, "kept", True, rebased))
    if verdict.valid and verdict.reached_goal:
        return rebased
    log.info("re-planning: the rest of the plan no longer fits the state (%s)",
             verdict.errors[0] if verdict.errors else "goal not reached")
    return []


class Stop(Exception):
    """An observer or executor cannot go on (a survey move failed, a recording ends): the
    loop ends there and says why."""


@dataclass
class Observation:
    """What an observer saw: the known objects' poses ``(n, 3)`` (in the scene's order),
    and for a camera the frame and its perception."""

    state: np.ndarray
    frame: Frame | None = None
    perceived: object | None = None  # a PerceivedScene
    timings_s: dict[str, float] = field(default_factory=dict)


class Observer(Protocol):
    def start(self) -> tuple[Scene, Observation]:
        """The case the loop solves (start = what is seen now, goal) and the first look."""

    def observe(self, index: int, expected: np.ndarray) -> Observation:
        """A later look; ``expected``: where the last action should have left each object."""


class Executor(Protocol):
    def execute(self, action: Action, index: int) -> ActionReport: ...

    def go_home(self) -> CommandResult | None: ...


Planner = Callable[[Scene, int, int], Plan]  # (the case from the observed state, seed, actions left) -> plan


def planner_for(cfg: Config, name: str | None = None, options: PlanOptions | None = None) -> Planner:
    """``plan_scene`` with ``name`` (default ``loop.planner``) and ``options`` (workers,
    budget, mode, time limit; the seed and the number of actions are the loop's).

    Every plan after the first is also bounded by ``loop.replan_time_limit_s``: a replan
    starts from a table that is mostly done, and an operator waits for it with the arm
    standing; what it found by its bound is executed, then the loop looks again."""
    name, options = name or cfg.loop.planner, options or PlanOptions()
    replan_limit = min(run_settings(options, cfg).time_limit_s, cfg.loop.replan_time_limit_s)
    made = 0

    def plan(scene: Scene, seed: int, n: int) -> Plan:
        nonlocal made
        opts = replace(options, seed=seed, max_actions=n, **({"time_limit_s": replan_limit} if made else {}))
        made += 1
        return plan_scene(scene, name, cfg, opts)
    return plan


@dataclass
class LoopStep:
    index: int
    state: np.ndarray
    errors: dict[str, PoseError]
    frame: Frame | None = None
    perceived: object | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    plan: Plan | None = None
    seed: int | None = None  # the seed ``plan`` was made with
    action: Action | None = None
    report: ActionReport | None = None
    scene: Scene | None = None  # the case the loop solves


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

    def timings(self) -> dict[str, float]:
        """The loop's own time (wall seconds) against the arm's: ``look`` (every survey look
        and its perception), ``plan`` (every plan, the first included), ``first_plan``,
        ``replan_max`` (the longest plan after the first) and ``act`` (the actions)."""
        plans = [s.timings_s["plan_s"] for s in self.steps if "plan_s" in s.timings_s]
        return {"look": round(sum(s.timings_s.get("look_s", 0.0) for s in self.steps), 3),
                "plan": round(sum(plans), 3), "first_plan": round(plans[0], 3) if plans else 0.0,
                "replan_max": round(max(plans[1:]), 3) if len(plans) > 1 else 0.0,
                "act": round(sum(s.timings_s.get("act_s", 0.0) for s in self.steps), 3)}

    def to_json(self) -> dict:
        return {
            "success": self.success,
            "actions": self.actions,
            "objects": {oid: {"position_error_m": e.position_m, "angle_error_rad": e.angle_rad}
                        for oid, e in self.final_errors().items()},
            "stopped": self.stopped,
            "replans": self.replans,
            "steps": len(self.steps),
            "timings_s": self.timings(),
        }


def _describe(scene: Scene, object_id: str) -> str:
    o = scene.objects[scene.index(object_id)]
    return f"{object_id} ({o.label})" if o.label else object_id


def run_loop(observer: Observer, make_executor: Callable[[Scene], Executor], planner: Planner, cfg: Config, *,
             seed: int, max_actions: int, on_step: Iterable[Callable[[LoopStep], None]] = (),
             dry_run: bool = False, max_grasp_failures: int = MAX_GRASP_FAILURES,
             settle_fraction: float = 1.0,
             on_phase: Callable[[str, LoopStep], None] | None = None) -> LoopResult:
    """Run the loop until every object is settled, at most ``max_actions`` actions.

    An object is settled when it is seen within ``settle_fraction`` of the execution
    tolerance of its goal: an observer that measures with an error (a camera:
    ``loop.settle_fraction``) keeps the rest of the tolerance for it, so an object seen
    just inside the tolerance, and in truth just outside, is placed again.  When the
    actions run out, or the planner has nothing to do, the loop is at goal if every
    object is within the whole tolerance.  ``dry_run``: plan once and send the whole plan
    to the executor (a recording cell), then stop.  ``max_grasp_failures``: after that
    many failed grips in a row on the same object (no seal, or the grip lost) the loop
    stops and names the object.  ``on_phase(name, step)``, when given, hears each part of a
    step as it happens (``look``: observed; ``plan``: planned; ``act``: the action about to
    run), for a live view and for stamping the session's messages when they happened."""
    callbacks = [c for c in on_step if c is not None]
    result = LoopResult(None)
    try:
        scene, obs = observer.start()
    except Stop as e:
        result.stopped = str(e)
        return result
    result.scene = scene
    executor = make_executor(scene)
    model = CollisionModel(scene, Rules.formats())
    pending: list[Action] = []
    expected = scene.start_state
    grip_failures: dict[str, int] = {}  # failed grips in a row, per object

    def emit(step: LoopStep) -> None:
        for c in callbacks:
            c(step)

    def phase(name: str, step: LoopStep) -> None:
        if on_phase is not None:
            on_phase(name, step)

    for k in range(max_actions + 1):
        if k > 0:
            try:
                obs = observer.observe(k, expected)
            except Stop as e:
                result.stopped = str(e)
                break
        errors = goal_errors(scene, obs.state)
        step = LoopStep(k, obs.state, errors, obs.frame, obs.perceived, dict(obs.timings_s), scene=scene)
        result.steps.append(step)
        phase("look", step)
        if all_within(errors, cfg, settle_fraction) or (k == max_actions and all_within(errors, cfg)):
            result.at_goal = True
            emit(step)
            break
        if k == max_actions:
            result.stopped = f"not at goal after {max_actions} actions"
            emit(step)
            break
        plan_state = onto_the_table(scene, snap_to_goal(scene, obs.state, errors, cfg, settle_fraction, model),
                                    cfg, model)
        conflicts = model.state_conflicts(plan_state)
        if conflicts:
            result.stopped = (f"the observed state cannot be planned from: {describe_conflict(scene, conflicts[0])} "
                              "(a perception error, or something moved on the table); check the last look")
            emit(step)
            break
        here = scene.with_start(plan_state)
        pending = still_fits(here, pending, cfg)
        if not pending:
            step.seed = seed + result.replans
            tic = time.perf_counter()
            step.plan = planner(here, step.seed, max_actions - k)
            step.timings_s["plan_s"] = time.perf_counter() - tic
            result.replans += 1
            pending = list(step.plan.actions)
            phase("plan", step)
            if not pending:
                result.at_goal = all_within(errors, cfg)  # the unsettled rest could not be improved
                result.stopped = "" if result.at_goal else "the planner found no action from the observed state"
                emit(step)
                break
            if dry_run:
                emit(step)
                for j, action in enumerate(pending):
                    result.dry_run_commands.extend(cmd for cmd, _ in executor.execute(action, j).commands)
                result.stopped = f"dry run: {len(pending)} planned actions shown as commands, nothing moved"
                return result
        step.action = pending.pop(0)
        phase("act", step)
        expected = obs.state.copy()
        expected[scene.index(step.action.object_id)] = step.action.end
        tic = time.perf_counter()
        try:
            step.report = executor.execute(step.action, k)
        except Stop as e:
            result.stopped = str(e)
            emit(step)
            break
        step.timings_s["act_s"] = time.perf_counter() - tic
        emit(step)
        oid = step.action.object_id
        if step.report.ok:
            grip_failures.pop(oid, None)
            continue
        pending = []
        if step.report.status not in GRIP_FAILURES:
            result.stopped = f"action {k} failed: {step.report.message}"
            break
        if step.report.status is Status.NO_GRIP:
            expected = obs.state.copy()  # never held: it is still where it was seen
        grip_failures[oid] = grip_failures.get(oid, 0) + 1
        if grip_failures[oid] >= max_grasp_failures:
            result.stopped = (f"{_describe(scene, oid)} could not be gripped: {grip_failures[oid]} failed grips in "
                              f"a row, the last at action {k}: {step.report.message or step.report.status.value}")
            log.warning("stopping: %s", result.stopped)
            break
    if result.actions and cfg.robot_time.return_home:
        home = executor.go_home()
        if home is not None and not home.ok:
            result.stopped = result.stopped or f"return home: {home.status.value}: {home.message}"
    return result
