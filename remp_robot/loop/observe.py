"""Observing the table with the camera: the look, the case from the first view and the
goal photo, the known objects tracked in every later view.

:class:`CameraObserver` is the loop's observer for a camera, live or recorded: it takes
``look(k) -> Frame`` (:func:`cell_look`: the survey move and a grab on a cell; a
recording's frames in replay) and perceives what it returns.  :func:`capture_view` is
the one recipe for a goal photo or a single look (survey, grab, perceive).
"""
from __future__ import annotations

import contextlib

import logging
import time
from typing import Callable, Sequence

import numpy as np
from shapely.geometry import Polygon

from remp_robot.backends.cell import make_cell
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.execution.survey import go_to_survey, grab_frame
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.scene_rules import scene_rule_breaks
from remp_robot.loop.engine import Observation, Stop
from remp_robot.model.frame import Frame
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.perception.association import associate
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.pipeline import PerceivedScene, perceive
from remp_robot.perception.polygons import PerceivedObject, objects_from_labels
from remp_robot.perception.segment import Segmenter, make_segmenter
from remp_robot.perception.tracking import observe_known

log = logging.getLogger(__name__)


class LoopError(InputError):
    """The loop cannot start or go on: the goal and the table do not describe the same objects."""


class LostTrackError(LoopError, Stop):
    """A later look misses a known object: the loop stops there (work was done and failed,
    exit 1 with the result), and a replay records it as a difference of the state."""


def cell_look(cell, cfg: Config, survey: bool = True) -> Callable[[int], Frame]:
    """``look(k)``: the camera over the table (``cell.survey_q``; none when ``survey`` is
    false: a dry run looks from where the arm stands) and one grab with the arm's pose."""
    def look(k: int) -> Frame:
        if survey:
            res = go_to_survey(cell.robot, cfg, cell.table.workspace)
            if not res.ok:
                raise Stop(f"survey move: {res.status.value}: {res.message}")
        return grab_frame(cell.camera, cell.robot, cfg)

    return look


def capture_view(cell, cfg: Config, survey: bool = True) -> tuple[Frame, PerceivedScene]:
    """One look on a connected cell: survey, grab, perceive (a goal photo's recipe)."""
    try:
        frame = cell_look(cell, cfg, survey)(0)
    except Stop as e:
        raise InputError(f"no view of the table: {e}") from None
    return frame, perceive(frame, cell.table.workspace, cfg)


def sim_goal_view(scene: Scene, cfg: Config, seed: int) -> tuple[Frame, PerceivedScene]:
    """The sim's goal photo of a case: the cell with the objects at their goal, one look."""
    with make_cell("sim", cfg, scene=scene, state=scene.goal_state, seed=seed) as cell:
        return capture_view(cell, cfg)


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
        decl = [Polygon(place_vertices(o.polygon, o.start)) for o in declared.objects]
        return [declared.objects[int(np.argmax([Polygon(o.polygon).intersection(d).area for d in decl]))].primitive
                for o in objs]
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
        reg = m.registration
        if reg.turn_ambiguous:
            log.warning("o%d (seen as %s): its outline looks the same turned round and its top shows no print "
                        "that tells which way: its goal is read at the smallest turn from where it lies, so its "
                        "footprint matches the goal photo's to within %.1f mm either way (its angle cannot be "
                        "checked)", i, o.color, cfg.perception.flip_footprint_m * 1000)
        objs.append(ObjectSpec(f"o{i}", np.asarray(o.polygon_local, float), float(o.height_m), prims[i],
                               np.asarray(o.pose, float), np.asarray(reg.pose, float), o.color,
                               label=f"seen as {o.color}"))
    scene = Scene(name, workspace, tuple(objs))
    breaks = scene_rule_breaks(scene)
    if breaks:
        raise LoopError(f"the perceived case is not a valid start/goal pair: {breaks[0]}")
    return scene


class CameraObserver:
    """The loop's camera: the first view and the goal photo make the case; later views
    find every known object near where it is expected (its first-seen outline, so poses
    stay in one frame per object)."""

    def __init__(self, look: Callable[[int], Frame], cfg: Config, goal_view: OrthoView, workspace: Workspace,
                 declared: Scene | None = None, name: str = "run"):
        self.look, self.cfg, self.goal_view, self.workspace = look, cfg, goal_view, workspace
        self.declared, self.name = declared, name
        self.segmenter = make_segmenter(cfg.perception.segmenter, cfg.perception)
        self.known: list[PerceivedObject] = []

    def _see(self, k: int) -> tuple[Frame, PerceivedScene, float]:
        tic = time.perf_counter()
        frame = self.look(k)
        return frame, perceive(frame, self.workspace, self.cfg, self.segmenter), time.perf_counter() - tic

    def start(self) -> tuple[Scene, Observation]:
        frame, seen, t = self._see(0)
        goal = goal_objects(self.goal_view, self.segmenter, self.cfg)
        scene = scene_from_views(list(seen.objects), goal, self.goal_view, self.workspace, self.cfg, self.declared,
                                 self.name)
        self.known = list(seen.objects)
        return scene, Observation(scene.start_state, frame, seen, {"look_s": t, **seen.timings_s})

    def observe(self, index: int, expected: np.ndarray) -> Observation:
        frame, seen, t = self._see(index)
        return Observation(self.track(seen, expected), frame, seen, {"look_s": t, **seen.timings_s})

    def track(self, seen: PerceivedScene, expected: np.ndarray) -> np.ndarray:
        """Poses of the known objects in a new view, each searched for near the pose it is
        expected at (:func:`~remp_robot.perception.tracking.observe_known`); an object not
        seen stops the loop with its name."""
        try:
            tr = observe_known(self.known, seen.view, expected, self.cfg.perception,
                               names=[f"o{i}" for i in range(len(self.known))])
        except InputError as e:
            raise LostTrackError(f"lost track of the objects: {e}") from None
        return tr.poses()

    def top_outlines(self) -> dict[str, np.ndarray]:
        """Per case object, its top face's measured outline in its frame (the dense
        contour of the first look): where the cups go is fitted to it, not to the
        simplified polygon, whose chords lie inside the face."""
        return {f"o{i}": np.asarray(o.outline_local, float) for i, o in enumerate(self.known)}


def run_on_cell(cell, cfg: Config, goal_view: OrthoView, *, declared: Scene | None = None, name: str = "run",
                seed: int = 0, recorder=None, progress: Callable | None = None):
    """The loop (:func:`~remp_robot.loop.engine.run_loop`) with the camera on a connected
    cell towards ``goal_view``; a dry-run cell looks once from where the arm stands and
    shows the plan's commands.  Every step goes to ``recorder.on_step`` and ``progress``.

    Ctrl-C, SIGTERM and SIGHUP stop the arm where it is (the vacuum is left as it is),
    close the session with the interruption, and raise ``KeyboardInterrupt`` (see
    :mod:`remp_robot.loop.signals`); the session is closed with the result otherwise."""
    from remp_robot.execution.executor import ActionExecutor
    from remp_robot.loop.engine import planner_for, run_loop
    from remp_robot.loop.signals import interrupt_on_signals

    observer = CameraObserver(cell_look(cell, cfg, survey=not cell.dry_run), cfg, goal_view, cell.table.workspace,
                              declared, name)
    watch_arm = getattr(recorder, "watch_arm", None)  # the session's arm frames while the loop runs
    watch = watch_arm(cell.robot) if watch_arm is not None else contextlib.nullcontext()
    with interrupt_on_signals(), watch:
        try:
            result = run_loop(observer, lambda scene: ActionExecutor(cell.robot, cell.gripper, scene, cfg,
                                                                     observer.top_outlines()),
                              planner_for(cfg), cfg, seed=seed, max_actions=cfg.planning.max_actions,
                              on_step=[recorder.on_step if recorder else None, progress], dry_run=cell.dry_run,
                              settle_fraction=cfg.loop.settle_fraction,
                              on_phase=getattr(recorder, "on_phase", None))
        except KeyboardInterrupt as e:
            cell.robot.stop()
            if recorder is not None:
                recorder.close(error=e)
            raise
        except BaseException as e:
            if recorder is not None:
                recorder.close(error=e)
            raise
    if recorder is not None:
        recorder.close(result)
    return result
