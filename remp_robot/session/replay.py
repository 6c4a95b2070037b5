"""Replay a session offline: perception and planning again on the recorded frames.

No hardware and no simulator: every recorded frame goes through ``perceive`` with the
replay's config (the recorded one, with ``--config``/``--set`` changes on top); the
known objects are found again as the loop finds them (step 0 builds the case from the
goal photo, later steps register the first-seen outlines with the recorded action as
the prior); where the loop planned, the replay plans again from its own state with the
recorded seed.  What differs from the recording beyond the tolerances is a
:class:`Difference`:

- ``objects``: another number of objects perceived;
- ``perceived_pose``: a perceived object's centroid or orientation (mod pi, the
  canonical frame's ambiguity) moved;
- ``scene``: the case could not be built, or its goal poses moved;
- ``state``: a known object's observed pose moved;
- ``at_goal``: an object counts as at goal in one and not in the other;
- ``plan``: the loop planned and the replay found no plan (or could not plan);
- ``first_action``: the first planned action moves another object or uses another
  primitive, or (same object and primitive) ends elsewhere.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from remp_robot.config import Config
from remp_robot.errors import InputError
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


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def config_changes(recorded: Config, replay: Config) -> dict[str, list]:
    """``key: [recorded, replay]`` for every key the replay changes."""
    a, b = _flat(recorded.model_dump(mode="json")), _flat(replay.model_dump(mode="json"))
    return {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def replay_config(session: Session, config_path=None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """The recorded config, then a YAML file's keys, then ``section.key=value`` overrides."""
    from remp_robot.config import load_config

    return load_config(config_path, overrides, base=session.config)


def _match(a: np.ndarray, b: np.ndarray) -> list[tuple[int, int]]:
    """Greedy one-to-one pairs ``(i, j)`` of ``(n, 2+)`` and ``(m, 2+)`` by xy distance."""
    if len(a) == 0 or len(b) == 0:
        return []
    d = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2)
    pairs, used_i, used_j = [], set(), set()
    for flat in np.argsort(d, axis=None):
        i, j = divmod(int(flat), d.shape[1])
        if i in used_i or j in used_j:
            continue
        pairs.append((i, j))
        used_i.add(i)
        used_j.add(j)
    return sorted(pairs)


def _angle_mod_pi(a: float, b: float) -> float:
    d = (a - b) % math.pi
    return float(min(d, math.pi - d))


def _observe(known, seen, expected: np.ndarray, cfg: Config) -> np.ndarray:
    """As the loop does: every known object found in the new view, registered with the
    pose it is expected at as the prior."""
    from remp_robot.perception.association import associate
    from remp_robot.perception.registration import register_object

    assoc = associate(known, list(seen.objects), seen.view.grid, cfg.perception)
    poses = []
    for i, o in enumerate(known):
        m = assoc.goal_of(i)
        reg = register_object(o.polygon_local, seen.objects[m.goal], seen.view.grid, prior=expected[i],
                              step_rad=cfg.perception.registration_step_rad)
        poses.append(reg.pose)
    return np.array(poses, dtype=float)


def replay_session(session: Session, cfg: Config | None = None, *, plan: bool = True, tol_m: float = 0.002,
                   tol_rad: float = 0.02, progress: Callable[[dict], None] | None = None) -> ReplayResult:
    """Replay ``session`` with ``cfg`` (default: the recorded config)."""
    from remp_robot.geometry.collision import CollisionModel, Rules
    from remp_robot.geometry.pose_error import goal_errors
    from remp_robot.loop.common import snap_to_goal
    from remp_robot.loop.percept import goal_objects, scene_from_views
    from remp_robot.perception.pipeline import perceive
    from remp_robot.perception.segment import make_segmenter
    from remp_robot.planning.api import PlanOptions, plan_scene

    recorded_cfg = session.config
    cfg = cfg or recorded_cfg
    out = ReplayResult(str(session.path), 0, config_changes=config_changes(recorded_cfg, cfg),
                       truncated=session.truncated, planned=plan)
    diffs = out.differences
    workspace = session.workspace
    if workspace is None:
        raise InputError(f"{session.path}: the session does not say the workspace size")
    segmenter = make_segmenter(cfg.perception.segmenter, cfg.perception)
    rec_scene = session.scene
    goal_view = session.goal_view()
    declared = session.declared
    tol_exec = (cfg.execution.position_tolerance_m, cfg.execution.angle_tolerance_rad)
    scene = known = state = model = None
    ids_map: dict[str, str] = {}  # replay id -> recorded id
    for st in session.steps:
        k = st.index
        row: dict[str, Any] = {"step": k}
        tic = time.perf_counter()
        try:
            seen = perceive(st.frame, workspace, cfg, segmenter)
        except InputError as e:
            diffs.append(Difference(k, "perception", f"perception failed: {e}"))
            out.steps += 1
            out.per_step.append(row)
            continue
        row["perceive_s"] = round(time.perf_counter() - tic, 3)
        rec_poses = st.perceived_poses
        new_poses = np.array([o.pose for o in seen.objects], dtype=float).reshape(-1, 3)
        row["objects"] = [len(rec_poses), len(new_poses)]
        if len(rec_poses) != len(new_poses):
            diffs.append(Difference(k, "objects", f"{len(new_poses)} objects perceived, {len(rec_poses)} recorded",
                                    recorded=len(rec_poses), replayed=len(new_poses)))
        worst_m = worst_rad = 0.0
        for i, j in _match(rec_poses, new_poses):
            dm = float(np.linalg.norm(rec_poses[i, :2] - new_poses[j, :2]))
            dr = _angle_mod_pi(rec_poses[i, 2], new_poses[j, 2])
            worst_m, worst_rad = max(worst_m, dm), max(worst_rad, dr)
            if dm > tol_m or dr > tol_rad:
                diffs.append(Difference(k, "perceived_pose", f"perceived object {i} moved {dm * 1e3:.1f} mm, "
                                        f"turned {math.degrees(dr):.1f} deg", object=f"#{i}",
                                        recorded=np.round(rec_poses[i], 5).tolist(),
                                        replayed=np.round(new_poses[j], 5).tolist()))
        row["perceived_max_m"], row["perceived_max_rad"] = round(worst_m, 6), round(worst_rad, 6)

        # the known objects' state, as the loop tracks it
        if k == 0 or scene is None:
            if k != 0:
                out.steps += 1
                out.per_step.append(row)
                continue
            if goal_view is None:
                diffs.append(Difference(k, "scene", "the goal photo was not recorded: no state to compare"))
            else:
                try:
                    goal = goal_objects(goal_view, segmenter, cfg)
                    scene = scene_from_views(list(seen.objects), goal, goal_view, workspace, cfg, declared,
                                             session.name)
                except InputError as e:
                    diffs.append(Difference(k, "scene", f"the case cannot be built: {e}"))
            if scene is not None:
                known = list(seen.objects)
                state = scene.start_state
                model = CollisionModel(scene, Rules.formats())
                if rec_scene is not None:
                    rec_start = rec_scene.start_state
                    for i, j in _match(state, rec_start):
                        ids_map[scene.objects[i].id] = rec_scene.objects[j].id
                    if len(scene.objects) != len(rec_scene.objects):
                        diffs.append(Difference(k, "scene", f"the case has {len(scene.objects)} objects, the "
                                                f"recorded one {len(rec_scene.objects)}"))
                    rec_goal = {o.id: o.goal for o in rec_scene.objects}
                    for o in scene.objects:
                        rg = rec_goal.get(ids_map.get(o.id, ""))
                        if rg is None:
                            continue
                        dm = float(np.linalg.norm(o.goal[:2] - rg[:2]))
                        dr = _angle_mod_pi(o.goal[2], rg[2])
                        if dm > tol_m or dr > tol_rad:
                            diffs.append(Difference(k, "scene", f"goal of {ids_map[o.id]} moved {dm * 1e3:.1f} mm, "
                                                    f"turned {math.degrees(dr):.1f} deg", object=ids_map[o.id],
                                                    recorded=np.round(rg, 5).tolist(),
                                                    replayed=np.round(o.goal, 5).tolist()))
        else:
            expected = state.copy()
            prev = session.steps[session.steps.index(st) - 1] if session.steps.index(st) > 0 else None
            if prev is not None and prev.action is not None and prev.action.get("path"):
                back = {v: kk for kk, v in ids_map.items()}
                rid = back.get(prev.action["object"], prev.action["object"])
                if rid in scene.ids:
                    expected[scene.index(rid)] = np.asarray(prev.action["path"][-1], dtype=float)
            try:
                state = _observe(known, seen, expected, cfg)
            except InputError as e:
                diffs.append(Difference(k, "state", f"lost track of the objects: {e}"))
                out.steps += 1
                out.per_step.append(row)
                scene = None
                continue
        if scene is None:
            out.steps += 1
            out.per_step.append(row)
            continue
        errors = goal_errors(scene, state)
        rec_state = {oid: st.state[i] for i, oid in enumerate(st.object_ids) if i < len(st.state)}
        rec_at_goal = {oid: bool(e) for oid, e in zip(st.object_ids, st.step_msg.get("at_goal") or [])}
        worst_m = worst_rad = 0.0
        for i, o in enumerate(scene.objects):
            rid = ids_map.get(o.id, o.id)
            if rid not in rec_state:
                continue
            dm = float(np.linalg.norm(state[i, :2] - rec_state[rid][:2]))
            dr = _angle_mod_pi(state[i, 2], rec_state[rid][2])
            worst_m, worst_rad = max(worst_m, dm), max(worst_rad, dr)
            if dm > tol_m or dr > tol_rad:
                diffs.append(Difference(k, "state", f"{rid} observed {dm * 1e3:.1f} mm, {math.degrees(dr):.1f} deg "
                                        "from the recorded pose", object=rid, recorded=np.round(rec_state[rid], 5).tolist(),
                                        replayed=np.round(state[i], 5).tolist()))
            now = errors[o.id].within(*tol_exec)
            if rid in rec_at_goal and rec_at_goal[rid] != now:
                diffs.append(Difference(k, "at_goal", f"{rid} is {'' if now else 'not '}at goal in the replay",
                                        object=rid, recorded=rec_at_goal[rid], replayed=now))
        row["state_max_m"], row["state_max_rad"] = round(worst_m, 6), round(worst_rad, 6)

        # planning, where the loop planned
        if plan and st.plan_msg is not None:
            row["recorded_first"] = _first(st.plan_doc)
            plan_state = snap_to_goal(scene, state, errors, cfg)
            if model.state_conflicts(plan_state):
                diffs.append(Difference(k, "plan", "the replayed state has overlapping objects: no plan"))
            else:
                seed = st.plan_msg.get("seed")
                opts = PlanOptions(seed=int(seed) if isinstance(seed, int) else cfg.seed,
                                   max_actions=cfg.planning.max_actions - k)
                tic = time.perf_counter()
                try:
                    new_plan = plan_scene(scene.with_start(plan_state), cfg.loop.planner, cfg, opts)
                except ValueError as e:
                    raise InputError(str(e)) from None
                row["plan_s"] = round(time.perf_counter() - tic, 3)
                row["replayed_actions"], row["recorded_actions"] = new_plan.n_actions, len(st.plan_doc["actions"])
                _compare_first(k, st.plan_doc, new_plan, ids_map, tol_m, tol_rad, diffs, row)
        out.steps += 1
        out.per_step.append(row)
        if progress:
            progress(row)
    return out


def _first(plan_doc: dict | None) -> dict | None:
    if not plan_doc or not plan_doc.get("actions"):
        return None
    a = plan_doc["actions"][0]
    return {"object": a["object"], "primitive": a["primitive"], "end": a["path"][-1]}


def _compare_first(k: int, rec_doc: dict, new_plan, ids_map: dict, tol_m: float, tol_rad: float,
                   diffs: list[Difference], row: dict) -> None:
    rec = _first(rec_doc)
    if not new_plan.actions:
        row["replayed_first"] = None
        if rec is not None:
            diffs.append(Difference(k, "plan", "the replay found no action; the loop did", recorded=rec))
        return
    a = new_plan.actions[0]
    new = {"object": ids_map.get(a.object_id, a.object_id), "primitive": a.primitive.value,
           "end": np.round(a.end, 6).tolist()}
    row["replayed_first"] = new
    if rec is None:
        diffs.append(Difference(k, "plan", "the replay found an action; the loop did not", replayed=new))
        return
    if (rec["object"], rec["primitive"]) != (new["object"], new["primitive"]):
        diffs.append(Difference(k, "first_action", f"first action: {new['primitive']} {new['object']} instead of "
                                f"{rec['primitive']} {rec['object']}", object=rec["object"], recorded=rec,
                                replayed=new))
        return
    dm = float(np.linalg.norm(np.subtract(rec["end"][:2], new["end"][:2])))
    dr = abs(float(angle_diff(rec["end"][2], new["end"][2])))
    if dm > tol_m or dr > tol_rad:
        diffs.append(Difference(k, "first_action", f"first action: {rec['primitive']} {rec['object']} ends "
                                f"{dm * 1e3:.1f} mm, {math.degrees(dr):.1f} deg from the recorded target",
                                object=rec["object"], recorded=rec, replayed=new))
