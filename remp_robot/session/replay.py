"""Replay a session offline: the loop engine again on the recorded frames, diffed step by step.

No hardware and no simulator: :func:`~remp_robot.loop.engine.run_loop` runs with the
camera observer on the recorded frames (perceived with the replay's config: the recorded
one, with ``--config``/``--set`` changes on top), the recorded action results as its
executor (nothing moves) and the recorded plans as its planner; where the engine plans,
the planner also runs again with the seed the engine gives the step (not with
``--no-plan``) and its first action is compared.  So the replay takes the loop's
decisions again — where to plan, which plan to keep, when a lost grip means a new plan —
with the same code as the run, and follows the recorded path whatever a time-bounded
planner finds today.  What differs from the recording beyond the tolerances is a :class:`Difference`:

- ``perception``: a frame could not be perceived; ``objects``: another number of objects;
  ``perceived_pose``: a perceived object's centroid or orientation (mod pi) moved;
- ``scene``: the case could not be built, or its goal poses moved;
- ``state``: a known object's tracked pose moved, or the objects were lost;
- ``at_goal``: an object counts as at goal in one and not in the other;
- ``plan``: one planned at a step and the other did not, or the replay found no plan;
- ``first_action``: the first planned action moves another object or uses another
  primitive, or (same object and primitive) ends elsewhere; ``seed``: another seed;
- ``action``: the step acts on another object or with another primitive;
- ``steps``: the replay ended at another step than the recording.
"""
from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from remp_robot.backends.commands import Status
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.execution.executor import ActionReport
from remp_robot.loop.engine import LoopStep, Stop, planner_for, run_loop
from remp_robot.loop.observe import CameraObserver, LoopError
from remp_robot.model.jsonable import flat
from remp_robot.model.plan import Action, Plan
from remp_robot.model.pose import angle_diff
from remp_robot.session.reader import Session

log = logging.getLogger(__name__)


@dataclass
class Difference:
    step: int
    kind: str
    message: str
    object: str | None = None
    recorded: Any = None
    replayed: Any = None

    def to_json(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


@dataclass
class ReplayResult:
    session: str
    steps: int
    differences: list[Difference] = field(default_factory=list)
    per_step: list[dict] = field(default_factory=list)
    config_changes: dict[str, list] = field(default_factory=dict)
    truncated: bool = False
    planned: bool = True

    @property
    def ok(self) -> bool:
        return not self.differences

    def to_json(self) -> dict:
        return {"steps": self.steps, "ok": self.ok, "differences": [d.to_json() for d in self.differences],
                "session": self.session, "per_step": self.per_step, "config_changes": self.config_changes,
                "truncated": self.truncated, "planned": self.planned}


def config_changes(recorded: Config, replay: Config) -> dict[str, list]:
    """``key: [recorded, replay]`` for every key the replay changes."""
    a, b = flat(recorded.model_dump(mode="json")), flat(replay.model_dump(mode="json"))
    return {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _match(a: np.ndarray, b: np.ndarray) -> list[tuple[int, int]]:
    """One-to-one pairs ``(i, j)`` of ``(n, 2+)`` and ``(m, 2+)`` with the least total xy distance."""
    if len(a) == 0 or len(b) == 0:
        return []
    rows, cols = linear_sum_assignment(np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2))
    return sorted(zip(rows.tolist(), cols.tolist()))


def _angle_mod_pi(a: float, b: float) -> float:
    d = (a - b) % math.pi
    return float(min(d, math.pi - d))


class _Recording:
    """The recording as the engine sees it: its frames (``look``), its action results
    (``execute``: nothing moves) and its plans (``plan``)."""

    def __init__(self, session: Session):
        self.steps = session.steps
        self.k = 0
        self.ids_map: dict[str, str] = {}  # replay id -> recorded id
        self.replanned: dict[int, Plan] = {}  # step -> the plan the replay made there

    def look(self, k: int):
        if k >= len(self.steps):
            raise Stop(f"the recording ends after {len(self.steps)} steps")
        self.k = k
        return self.steps[k].frame

    def execute(self, action: Action, index: int) -> ActionReport:
        rec = self.steps[index].action
        if rec is None or rec.status is None:
            raise Stop(f"the recording has no action result at step {index}")
        return ActionReport(index, action.object_id, action.primitive.value, Status(rec.status), rec.message or "")

    def go_home(self) -> None:
        return None

    def plan(self, scene, seed: int, max_actions: int) -> Plan:
        """The recorded plan in force at this step (made here, or the rest of an earlier one)."""
        made = [j for j in range(self.k + 1) if self.steps[j].plan_msg is not None]
        if not made:
            raise Stop(f"step {self.k}: no plan was recorded up to here")
        j = made[-1]
        plan = self.steps[j].plan
        done = sum(1 for st in self.steps[j:self.k] if st.action is not None)
        back = {rid: oid for oid, rid in self.ids_map.items()}
        actions = [Action(back.get(a.object_id, a.object_id), a.primitive, a.path, a.cost, a.extra)
                   for a in plan.actions[done:]]
        if any(a.object_id not in scene.ids for a in actions):
            raise Stop(f"step {self.k}: the recorded plan moves an object the replay does not know")
        return Plan(plan.scene, plan.planner, plan.solved, actions)


class _ReplayObserver:
    """The camera observer on the recorded frames; a frame it cannot perceive or objects it
    loses are a difference, and the replay ends there."""

    def __init__(self, inner: CameraObserver, diffs: list[Difference]):
        self.inner, self.diffs = inner, diffs

    def _call(self, k: int, lost: str, fn, *args):
        """``fn(*args)``; a :class:`LoopError` is a ``lost`` difference, any other input error a ``perception`` one."""
        try:
            return fn(*args)
        except InputError as e:
            self.diffs.append(Difference(k, lost if isinstance(e, LoopError) else "perception", str(e)))
            raise Stop(f"step {k}: {e}") from None

    def start(self):
        return self._call(0, "scene", self.inner.start)

    def observe(self, index: int, expected: np.ndarray):
        return self._call(index, "state", self.inner.observe, index, expected)


class _Differ:
    """Each replayed step against the recorded one (an ``on_step`` of the engine)."""

    def __init__(self, session: Session, rec: _Recording, cfg: Config, out: ReplayResult, plan: bool, tol_m: float,
                 tol_rad: float, progress: Callable[[dict], None] | None):
        self.session, self.rec, self.cfg, self.out, self.plan = session, rec, cfg, out, plan
        self.tol_m, self.tol_rad, self.progress = tol_m, tol_rad, progress

    def _diff(self, *a, **kw) -> None:
        self.out.differences.append(Difference(*a, **kw))

    def __call__(self, step: LoopStep) -> None:
        k, st = step.index, self.session.steps[step.index]
        row: dict[str, Any] = {"step": k, "perceive_s": round(step.timings_s.get("look_s", 0.0), 3)}
        self._perception(k, st, step, row)
        if k == 0:
            self._scene(step)
        self._state(k, st, step, row)
        self._plan(k, st, step, row)
        self._action(k, st, step)
        self.out.steps += 1
        self.out.per_step.append(row)
        if self.progress:
            self.progress(row)

    def _perception(self, k, st, step, row) -> None:
        rec_poses = st.perceived_poses
        new_poses = np.array([o.pose for o in step.perceived.objects], dtype=float).reshape(-1, 3)
        row["objects"] = [len(rec_poses), len(new_poses)]
        if len(rec_poses) != len(new_poses):
            self._diff(k, "objects", f"{len(new_poses)} objects perceived, {len(rec_poses)} recorded",
                       recorded=len(rec_poses), replayed=len(new_poses))
        worst_m = worst_rad = 0.0
        for i, j in _match(rec_poses, new_poses):
            dm = float(np.linalg.norm(rec_poses[i, :2] - new_poses[j, :2]))
            dr = _angle_mod_pi(rec_poses[i, 2], new_poses[j, 2])
            worst_m, worst_rad = max(worst_m, dm), max(worst_rad, dr)
            if dm > self.tol_m or dr > self.tol_rad:
                self._diff(k, "perceived_pose", f"perceived object {i} moved {dm * 1e3:.1f} mm, turned "
                           f"{math.degrees(dr):.1f} deg", object=f"#{i}", recorded=np.round(rec_poses[i], 5).tolist(),
                           replayed=np.round(new_poses[j], 5).tolist())
        row["perceived_max_m"], row["perceived_max_rad"] = round(worst_m, 6), round(worst_rad, 6)

    def _scene(self, step) -> None:
        scene, rec_scene = step.scene, self.session.scene
        if rec_scene is None:
            return
        ids = self.rec.ids_map
        for i, j in _match(scene.start_state, rec_scene.start_state):
            ids[scene.objects[i].id] = rec_scene.objects[j].id
        if len(scene.objects) != len(rec_scene.objects):
            self._diff(0, "scene", f"the case has {len(scene.objects)} objects, the recorded one "
                       f"{len(rec_scene.objects)}")
        rec_goal = {o.id: o.goal for o in rec_scene.objects}
        for o in scene.objects:
            rg = rec_goal.get(ids.get(o.id, ""))
            if rg is None:
                continue
            dm, dr = float(np.linalg.norm(o.goal[:2] - rg[:2])), _angle_mod_pi(o.goal[2], rg[2])
            if dm > self.tol_m or dr > self.tol_rad:
                self._diff(0, "scene", f"goal of {ids[o.id]} moved {dm * 1e3:.1f} mm, turned {math.degrees(dr):.1f} "
                           "deg", object=ids[o.id], recorded=np.round(rg, 5).tolist(),
                           replayed=np.round(o.goal, 5).tolist())

    def _state(self, k, st, step, row) -> None:
        tol = (self.cfg.execution.position_tolerance_m, self.cfg.execution.angle_tolerance_rad)
        rec_state = {oid: st.state[i] for i, oid in enumerate(st.object_ids) if i < len(st.state)}
        rec_at_goal = {oid: bool(e) for oid, e in zip(st.object_ids, st.step_msg.at_goal or [])}
        worst_m = worst_rad = 0.0
        for i, o in enumerate(step.scene.objects):
            rid = self.rec.ids_map.get(o.id, o.id)
            if rid not in rec_state:
                continue
            dm = float(np.linalg.norm(step.state[i, :2] - rec_state[rid][:2]))
            dr = _angle_mod_pi(step.state[i, 2], rec_state[rid][2])
            worst_m, worst_rad = max(worst_m, dm), max(worst_rad, dr)
            if dm > self.tol_m or dr > self.tol_rad:
                self._diff(k, "state", f"{rid} observed {dm * 1e3:.1f} mm, {math.degrees(dr):.1f} deg from the "
                           "recorded pose", object=rid, recorded=np.round(rec_state[rid], 5).tolist(),
                           replayed=np.round(step.state[i], 5).tolist())
            now = step.errors[o.id].within(*tol)
            if rid in rec_at_goal and rec_at_goal[rid] != now:
                self._diff(k, "at_goal", f"{rid} is {'' if now else 'not '}at goal in the replay", object=rid,
                           recorded=rec_at_goal[rid], replayed=now)
        row["state_max_m"], row["state_max_rad"] = round(worst_m, 6), round(worst_rad, 6)

    def _plan(self, k, st, step, row) -> None:
        recorded, replayed = st.plan_msg is not None, step.plan is not None
        if recorded != replayed:
            self._diff(k, "plan", "the replay planned here, the loop kept its plan" if replayed else
                       "the loop planned here, the replay kept its plan")
        if replayed and st.plan_msg is not None and st.plan_msg.seed not in (None, step.seed):
            self._diff(k, "seed", f"planned with seed {step.seed}, the loop with {st.plan_msg.seed}",
                       recorded=st.plan_msg.seed, replayed=step.seed)
        new_plan = self.rec.replanned.get(k)
        if not (recorded and new_plan is not None):
            return
        rec = row["recorded_first"] = _first(st.plan)
        row["plan_s"] = round(step.timings_s.get("plan_s", 0.0), 3)
        row["replayed_actions"], row["recorded_actions"] = new_plan.n_actions, st.plan.n_actions
        new = row["replayed_first"] = _first(new_plan, self.rec.ids_map)
        if new is None:
            if rec is not None:
                self._diff(k, "plan", "the replay found no action; the loop did", recorded=rec)
            return
        if rec is None:
            self._diff(k, "plan", "the replay found an action; the loop did not", replayed=new)
            return
        if (rec["object"], rec["primitive"]) != (new["object"], new["primitive"]):
            self._diff(k, "first_action", f"first action: {new['primitive']} {new['object']} instead of "
                       f"{rec['primitive']} {rec['object']}", object=rec["object"], recorded=rec, replayed=new)
            return
        dm = float(np.linalg.norm(np.subtract(rec["end"][:2], new["end"][:2])))
        dr = abs(float(angle_diff(rec["end"][2], new["end"][2])))
        if dm > self.tol_m or dr > self.tol_rad:
            self._diff(k, "first_action", f"first action: {rec['primitive']} {rec['object']} ends {dm * 1e3:.1f} "
                       f"mm, {math.degrees(dr):.1f} deg from the recorded target", object=rec["object"],
                       recorded=rec, replayed=new)

    def _action(self, k, st, step) -> None:
        if step.action is None or st.action is None:
            return
        new = (self.rec.ids_map.get(step.action.object_id, step.action.object_id), step.action.primitive.value)
        if new != (st.action.object, st.action.primitive):
            self._diff(k, "action", f"{new[1]} {new[0]} instead of {st.action.primitive} {st.action.object}",
                       object=st.action.object)


def _first(plan: Plan, ids: dict[str, str] | None = None) -> dict | None:
    """The first action of ``plan`` (its object through ``ids``: replay id -> recorded id), or None."""
    if not plan.actions:
        return None
    a = plan.actions[0]
    return {"object": (ids or {}).get(a.object_id, a.object_id), "primitive": a.primitive.value,
            "end": np.round(a.end, 6).tolist()}


def replay_session(session: Session, cfg: Config | None = None, *, plan: bool = True, tol_m: float = 0.002,
                   tol_rad: float = 0.02, progress: Callable[[dict], None] | None = None) -> ReplayResult:
    """Replay ``session`` with ``cfg`` (default: the recorded config)."""
    recorded_cfg = session.config
    cfg = cfg or recorded_cfg
    out = ReplayResult(str(session.path), 0, config_changes=config_changes(recorded_cfg, cfg),
                       truncated=session.truncated, planned=plan)
    if session.workspace is None:
        raise InputError(f"{session.path}: the session does not say the workspace size")
    goal_view = session.goal_view()
    if goal_view is None:
        out.differences.append(Difference(0, "scene", "the goal photo was not recorded: no case to replay"))
        return out
    if not session.steps:
        return out
    rec = _Recording(session)
    observer = _ReplayObserver(CameraObserver(rec.look, cfg, goal_view, session.workspace, session.declared,
                                              session.name), out.differences)
    again = planner_for(cfg)

    def planned(scene, seed, n):
        """Plan again (to compare), then go on with the recorded plan: every later step
        replays what the loop did, whatever a time-bounded planner finds today."""
        if plan:
            try:
                rec.replanned[rec.k] = again(scene, seed, n)
            except ValueError as e:
                raise InputError(str(e)) from None
        return rec.plan(scene, seed, n)

    differ = _Differ(session, rec, cfg, out, plan, tol_m, tol_rad, progress)
    # a session recorded before loop.settle_fraction existed settled objects on the whole tolerance
    settle = cfg.loop.settle_fraction if "settle_fraction" in cfg.loop.model_fields_set else 1.0
    result = run_loop(observer, lambda scene: rec, planned, cfg, seed=session.start.seed or 0,
                      max_actions=cfg.planning.max_actions, on_step=[differ], settle_fraction=settle)
    if len(result.steps) != len(session.steps):
        out.differences.append(Difference(len(result.steps), "steps", f"the replay ended after {len(result.steps)} "
                                          f"steps ({result.stopped or 'at goal'}), the recording has "
                                          f"{len(session.steps)}", recorded=len(session.steps),
                                          replayed=len(result.steps)))
    return out
