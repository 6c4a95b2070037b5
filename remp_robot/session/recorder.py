"""Record a loop run to ``<dir>/session.mcap`` step by step, crash-safe.

Use::

    rec = SessionRecorder(session_dir("recordings", scene.name), cfg, name=scene.name,
                          goal_view=view, workspace=workspace, declared=declared, seed=seed)
    result = run_on_cell(cell, cfg, view, recorder=rec)  # closes it with the result or the error

The messages go through a :class:`~remp_robot.session.feed.SessionFeed` (the SDK's
context), whose sinks are the SDK's MCAP writer on the session file and, with ``--live``,
the Foxglove WebSocket server: both get the same channels.  Each part of a step is sent
when it happens (the look, the plan, each command as it comes back, the step's record
last), stamped with that time.  The file is written in zstd chunks; after each step the
chunk is finished and the file flushed (and fsynced), so a run killed at any moment
(SIGKILL, power cut once fsynced) leaves a file that :func:`~remp_robot.session.reader.read_session`
reads up to the last complete step.  A step is complete once its ``/remp/step`` message
(written last) is on disk.  ``session.json`` beside it is rewritten atomically after
each step (name, started, steps, outcome ``running`` until :meth:`close`), so listing
sessions needs no MCAP parsing.  The layout is in ``docs/sessions.md``.
"""
from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import platform
import re
import socket
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from remp_robot import __version__
from remp_robot.config import Config
from remp_robot.model.files import atomic_path, ensure_dir
from remp_robot.model.jsonable import jsonable
from remp_robot.session import INDEX_NAME, MCAP_NAME, SESSION_FORMAT
from remp_robot.session import view3d
from remp_robot.session.feed import FeedLogHandler, SessionFeed

log = logging.getLogger(__name__)


def session_dir(root: str | Path, name: str, when: datetime | None = None) -> Path:
    """``<root>/<YYYYmmdd-HHMMSS>-<name>``: the default folder of a new session (a
    ``-2``, ``-3`` ... suffix when it exists already)."""
    when = when or datetime.now()
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "run"
    return free_path(Path(root) / f"{when:%Y%m%d-%H%M%S}-{slug}")


def free_path(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3`` ... when it exists."""
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def encode_image(img: np.ndarray, fmt: str = "png", jpeg_quality: int = 90) -> bytes:
    """``img``: RGB uint8 ``(H, W, 3)``, or one channel uint8/uint16 ``(H, W)`` (PNG only)."""
    import cv2

    a = np.ascontiguousarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", a, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", a, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    else:
        raise ValueError(f"image format must be png or jpeg, got {fmt!r}")
    if not ok:
        raise ValueError(f"cannot encode a {a.shape} {a.dtype} image as {fmt}")
    return buf.tobytes()


def _goal_photo_files(goal_view, goal_photo: Path | None, workspace) -> dict[str, bytes]:
    """The goal photo and its height map, as bytes (written from the view if no file is given)."""
    from remp_robot.perception.goal_photo import height_path, write_goal_photo

    if goal_photo is not None:
        goal_photo = Path(goal_photo)
        files = {"goal.png": goal_photo.read_bytes()}
        if height_path(goal_photo).exists():
            files["goal.height.png"] = height_path(goal_photo).read_bytes()
        return files
    if goal_view is None or workspace is None:
        return {}
    with tempfile.TemporaryDirectory(prefix="remp-goal-") as tmp:
        p = write_goal_photo(goal_view, Path(tmp) / "goal.png", workspace.width, workspace.depth)
        return {"goal.png": p.read_bytes(), "goal.height.png": height_path(p).read_bytes()}


def _versions() -> dict:
    from importlib import metadata

    out = {"remp-robot": __version__, "python": sys.version.split()[0], "platform": platform.platform()}
    for pkg in ("numpy", "opencv-python-headless", "pybullet", "ompl", "open3d", "mcap", "foxglove-sdk", "shapely",
                "torch", "segment-anything"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[pkg] = metadata.version(pkg)
    return out


def _round(v: Any, nd: int = 6):
    return np.round(np.asarray(v, dtype=float), nd).tolist()


class SessionRecorder:
    """Writes one session folder: ``session.mcap`` and ``session.json``.

    directory: the session folder (created; see :func:`session_dir` for the default name);
      None: nothing is written, the messages go to the feed's other sinks only (``--live``
      with ``--no-record``).
    cfg: the run's config (attached as ``config.yaml``).
    goal_view / goal_photo: the goal (attached as ``goal.png`` + ``goal.height.png``).
      The case the loop solves is written from the first step's ``scene``.
    declared: the case file given with ``--scene`` (attached as ``declared_scene.json``).
    seed: the loop's seed (each plan is recorded with the seed the loop made it with, ``LoopStep.seed``).
    color_format: ``png`` (lossless: replay sees exactly what the loop saw) or ``jpeg``.
    calibration_dir: its ``*.yaml`` files are attached as ``calibration/<name>``.
    meta: free JSON-able notes (backend, command line ...), kept in the start message.
    strict: a recording error is raised from :meth:`on_step` (else logged, the run goes on
      and :attr:`failed` says why the recording stopped).
    feed: the channels' :class:`SessionFeed` (give the one a live view serves; default a new one).
    """

    def __init__(self, directory: str | Path | None, cfg: Config, *, name: str = "run", goal_view=None,
                 goal_photo: str | Path | None = None, workspace=None, declared=None, seed: int = 0,
                 color_format: str = "png", jpeg_quality: int = 90, calibration_dir: str | Path | None = "calibration",
                 meta: dict | None = None, fsync: bool = True, strict: bool = False, feed: SessionFeed | None = None):
        if color_format not in ("png", "jpeg"):
            raise ValueError(f"color_format must be png or jpeg, got {color_format!r}")
        self.dir = ensure_dir(directory) if directory is not None else None  # cannot be made: OutputError (exit 2)
        self.path = self.dir / MCAP_NAME if self.dir is not None else None
        self.index_path = self.dir / INDEX_NAME if self.dir is not None else None
        self.cfg, self.name, self.seed = cfg, name, int(seed)
        self.goal_view, self.workspace, self.declared = goal_view, workspace, declared
        self.color_format, self.jpeg_quality = color_format, int(jpeg_quality)
        self.fsync, self.strict = fsync, strict
        self.failed: str | None = None
        self.closed = False
        self.steps = 0
        self.actions = 0
        self.plans = 0
        self.scene = None
        self.feed = feed or SessionFeed()
        self._sent: dict[int, set[str]] = {}  # step -> the parts already sent (look, plan)
        self._plan: list = []  # the actions of the last plan, for drawing what is left of it
        self.busy_s = 0.0  # wall time the run's own threads spent in this recorder (its cost to the run)
        self._arm = None  # the ArmSampler of watch_arm, whose own thread's time is counted apart
        self._t0 = time.time()
        self._started = datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")
        # the SDK writes the file itself (a path, not a Python file object: its writer then
        # never needs the GIL, which a second thread logging at the same time may hold);
        # this read-only descriptor is for fsync, which syncs the file whichever fd asks
        tic = time.perf_counter()
        self._writer = self.feed.open_mcap(self.path) if self.path is not None else None
        self._fd = os.open(self.path, os.O_RDONLY) if self.path is not None else None
        self._log_handler = FeedLogHandler(self.feed)
        logging.getLogger("remp_robot").addHandler(self._log_handler)
        if self._writer is not None:
            self._attach_start(goal_photo, calibration_dir)
        ws = {"width": workspace.width, "depth": workspace.depth} if workspace is not None else None
        self._publish("/remp/session", {
            "format": SESSION_FORMAT, "name": name, "started": self._started, "version": __version__,
            "seed": self.seed, "config": cfg.model_dump(mode="json"), "workspace": ws,
            "color_format": color_format, "meta": jsonable(meta or {})})
        from remp_robot.session.arm import cell_urdf

        self._publish("/robot_description", {"name": "ur5e_vgc10", "data": cell_urdf(cfg)})
        self.print_line(f"session {name} started (remp-robot {__version__})"
                        + (f", recording to {self.dir}" if self.dir is not None else ", not recorded"))
        self._sync()
        self._write_index("running")
        self.busy_s += time.perf_counter() - tic

    # -- writing -----------------------------------------------------------------------

    def _publish(self, topic: str, payload, t_ns: int | None = None) -> None:
        """``payload``: a JSON-able dict (``remp.*``, checked) or an SDK message object."""
        self.feed.log(topic, _clean(payload) if isinstance(payload, dict) else payload, t_ns)

    def print_line(self, text: str, level: str = "INFO") -> None:
        """A line the command printed, as a ``foxglove.Log`` on ``/log``."""
        if not self.closed:
            tic = time.perf_counter()
            with contextlib.suppress(Exception):
                self.feed.log("/log", view3d.log_line(text, time.time_ns(), level=level))
            self.busy_s += time.perf_counter() - tic

    def watch_arm(self, robot):
        """A context manager: the arm's frames on ``/tf`` from ``robot``'s joints while it is held
        (:class:`~remp_robot.session.arm.ArmSampler`)."""
        from remp_robot.session.arm import ArmSampler

        self._arm = ArmSampler(self.feed, robot, self.cfg)
        return self._arm

    def _sync(self) -> None:
        if self._writer is None:
            return
        self._writer.flush()  # finishes the chunk and hands it to the OS
        if self.fsync:
            os.fsync(self._fd)

    def _attach(self, name: str, media_type: str, data: bytes) -> None:
        t = time.time_ns()
        self._writer.attach(create_time=t, log_time=t, name=name, media_type=media_type, data=data)

    def _attach_start(self, goal_photo, calibration_dir) -> None:
        self._attach("config.yaml", "application/yaml",
                     yaml.safe_dump(self.cfg.model_dump(mode="json"), sort_keys=False).encode())
        self._attach("version.json", "application/json", json.dumps(_versions(), indent=1).encode())
        if calibration_dir is not None and Path(calibration_dir).is_dir():
            for f in sorted(Path(calibration_dir).glob("*.yaml")):
                self._attach(f"calibration/{f.name}", "application/yaml", f.read_bytes())
        if self.declared is not None:
            from remp_robot.model.io import scene_to_dict

            self._attach("declared_scene.json", "application/json",
                         json.dumps(scene_to_dict(self.declared), indent=1).encode())
        for fname, data in _goal_photo_files(self.goal_view, goal_photo, self.workspace).items():
            self._attach(fname, "image/png", data)

    def _write_index(self, outcome: str, extra: dict | None = None) -> None:
        if self.index_path is None:
            return
        doc = {"format": SESSION_FORMAT, "name": self.name, "started": self._started,
               "started_unix": round(self._t0, 3), "updated_unix": round(time.time(), 3),
               "duration_s": round(time.time() - self._t0, 3), "steps": self.steps, "actions": self.actions,
               "plans": self.plans, "outcome": outcome, "mcap": MCAP_NAME, "version": __version__,
               "pid": os.getpid(), "host": socket.gethostname(), **(extra or {})}
        if self.failed:
            doc["recording_error"] = self.failed
        with atomic_path(self.index_path) as tmp, open(tmp, "w", encoding="utf-8") as f:
            json.dump(_clean(doc), f, indent=1)
            f.flush()
            if self.fsync:
                os.fsync(f.fileno())

    # -- the loop's callbacks ----------------------------------------------------------------

    def set_scene(self, scene, step: int | None = None, final: bool = False) -> None:
        """Record the case the loop solves (called at step 0 by itself when it can)."""
        from remp_robot.model.io import scene_to_dict

        self.scene = scene
        self._publish("/remp/scene", {"step": step, "final": final, "scene": scene_to_dict(scene)})

    def _guarded(self, step, what) -> None:
        if self.closed or self.failed:
            return
        tic = time.perf_counter()
        try:
            what(step)
        except Exception as e:  # the run matters more than its recording
            self.failed = f"step {getattr(step, 'index', '?')}: {type(e).__name__}: {e}"
            log.error("session recording stopped: %s", self.failed, exc_info=True)
            if self.strict:
                raise
        finally:
            self.busy_s += time.perf_counter() - tic

    def on_phase(self, name: str, step) -> None:
        """The loop's ``on_phase``: send the look, the plan, the next action as they happen."""
        self._guarded(step, {"look": self._look, "plan": self._planned, "act": self._acting}.get(name, _nothing))

    def on_step(self, step) -> None:
        """The loop's ``on_step``: write the rest of a completed :class:`LoopStep` and its record."""
        self._guarded(step, self._record)

    def _at_goal(self, step) -> tuple[list[str], list[bool]]:
        ids = [o.id for o in self.scene.objects] if self.scene is not None else sorted(step.errors)
        tol = (self.cfg.execution.position_tolerance_m, self.cfg.execution.angle_tolerance_rad)
        return ids, [bool(step.errors[i].within(*tol)) if i in step.errors else False for i in ids]

    def _scene_3d(self, step, t: int, actions=(), first: int = 0) -> None:
        """The whole 3-D scene (``/scene``): table, fence, objects as seen, goals, what is left of the plan."""
        if self.scene is None:
            return
        fixed = []
        if self.workspace is not None:
            c = self.cfg.cell
            fixed = view3d.table_entities(self.workspace.width, self.workspace.depth, c.fence_margin_m,
                                          c.fence_max_z_m, t)
        self._publish("/scene", view3d.scene_update(self.scene, step.state, t, at_goal=self._at_goal(step)[1],
                                                    actions=actions, first_index=first, fixed=fixed), t)

    def _look(self, step) -> None:
        k = int(step.index)
        if k == 0 and self.scene is None and getattr(step, "scene", None) is not None:
            self.set_scene(step.scene, step=k)
        t = time.time_ns()
        if step.frame is not None:
            self._record_frame(k, step.frame, t)
        if step.perceived is not None:
            self._record_perception(k, step.perceived, t)
        self._scene_3d(step, t)
        self._sent.setdefault(k, set()).add("look")

    def _planned(self, step) -> None:
        from remp_robot.model.io import plan_to_dict

        k, t = int(step.index), time.time_ns()
        self._publish("/remp/plan", {"step": k, "seed": step.seed, "planner": step.plan.planner,
                                     "plan_s": step.timings_s.get("plan_s"), "plan": plan_to_dict(step.plan)}, t)
        self.plans += 1
        self._plan = list(step.plan.actions)
        self._scene_3d(step, t, self._plan)
        self._sent.setdefault(k, set()).add("plan")

    def _acting(self, step) -> None:
        a, t = step.action, time.time_ns()
        j = next((i for i, b in enumerate(self._plan) if b is a), None)
        left = self._plan[j:] if j is not None else [a]
        self._scene_3d(step, t, left, j or 0)
        self._publish("/remp/action", {"step": int(step.index), "object": a.object_id, "primitive": a.primitive.value,
                                       "path": _round(a.path), "status": None}, t)

    def _record(self, step) -> None:
        k = int(step.index)
        sent = self._sent.pop(k, set())
        if "look" not in sent:
            self._look(step)
        if step.plan is not None and "plan" not in sent:
            self._planned(step)
        t = time.time_ns()
        if step.report is not None:
            r = step.report
            times = list(getattr(r, "command_times_ns", []))
            for seq, (cmd, res) in enumerate(r.commands):
                tc = times[seq] if seq < len(times) else t
                self._publish("/remp/command", {"step": k, "action_index": r.index, "seq": seq, "command": cmd,
                                                "result": res}, tc)
                if cmd.get("kind") == "vacuum":
                    on = bool(cmd.get("on"))
                    self._publish("/remp/vacuum", {
                        "step": k, "on": on, "status": str(res.get("status")), "channels": list(cmd.get("channels") or []),
                        "holding": on and res.get("status") == "ok", "pct": cmd.get("vacuum_pct")}, tc)
            a = step.action
            self._publish("/remp/action", {
                "step": k, "object": r.object_id, "primitive": r.primitive,
                "path": _round(a.path) if a is not None else None, "status": r.status.value, "message": r.message,
                "robot_time_s": r.robot_time_s, "act_s": step.timings_s.get("act_s"), "commands": len(r.commands)}, t)
            self.actions += 1
        elif step.action is not None and "act" not in sent:
            a = step.action
            self._publish("/remp/action", {"step": k, "object": a.object_id, "primitive": a.primitive.value,
                                           "path": _round(a.path), "status": None}, t)
        ids, at_goal = self._at_goal(step)
        errors = {oid: {"position_m": e.position_m, "angle_rad": e.angle_rad} for oid, e in step.errors.items()}
        frame = step.frame
        self._publish("/remp/step", {
            "step": k, "object_ids": ids, "state": _round(step.state), "errors": errors, "at_goal": at_goal,
            "timings_s": {kk: float(v) for kk, v in step.timings_s.items()},
            "tcp_pose_in_base": frame.extra.get("tcp_pose_in_base") if frame is not None else None,
            "frame_timestamp": frame.timestamp if frame is not None else None,
            "planned": step.plan is not None, "acted": step.report is not None,
            "wall_s": round(time.time() - self._t0, 4)}, t)
        self.steps += 1
        self._sync()
        self._write_index("running")

    def _record_frame(self, k: int, frame, t: int) -> None:
        self._publish("/camera/color", view3d.compressed_image(
            encode_image(frame.color, self.color_format, self.jpeg_quality), self.color_format, "camera", t), t)
        self._publish("/camera/depth", view3d.depth_image(frame.depth_raw.astype(np.uint16), t), t)
        self._publish("/camera/calibration", view3d.calibration(frame.intrinsics, t), t)
        T = frame.T_camera_in_workspace
        self._publish("/tf", view3d.cell_transforms(self.cfg.cell.workspace_in_base, T, t), t)
        ki = frame.intrinsics
        self._publish("/camera/info", {
            "step": k, "depth_scale_m": frame.depth_scale_m, "camera": frame.camera, "timestamp": frame.timestamp,
            "intrinsics": {"width": ki.width, "height": ki.height, "fx": ki.fx, "fy": ki.fy, "cx": ki.cx, "cy": ki.cy},
            "T_camera_in_workspace": np.asarray(T, float).tolist() if T is not None else None,
            "color_format": self.color_format, "extra": jsonable(frame.extra)}, t)

    def _record_perception(self, k: int, seen, t: int) -> None:
        view = seen.view
        g = view.grid
        self._publish("/perception/ortho", view3d.compressed_image(encode_image(view.color, "png"), "png", "ortho", t), t)
        labels = np.asarray(seen.segmentation.labels)
        lab = labels.astype(np.uint8 if labels.max(initial=0) < 256 else np.uint16)
        self._publish("/perception/labels", view3d.compressed_image(encode_image(lab, "png"), "png", "ortho", t), t)
        objs = [{"polygon": _round(o.polygon), "polygon_local": _round(o.polygon_local), "pose": _round(o.pose),
                 "height_m": round(float(o.height_m), 6), "color": o.color, "area_m2": round(float(o.area_m2), 8),
                 "bbox_px": list(o.bbox_px), "label": int(o.label)} for o in seen.objects]
        self._publish("/perception/annotations", view3d.perceived_outlines(seen.objects, g, t), t)
        tb = seen.table
        self._publish("/remp/perception", {
            "step": k, "segmenter": seen.segmentation.segmenter, "objects": objs,
            "grid": {"resolution_m": g.resolution_m, "rows": g.rows, "cols": g.cols},
            "table": {"normal": _round(tb.normal), "offset_m": float(tb.offset_m), "tilt_rad": float(tb.tilt_rad),
                      "inliers": int(tb.inliers)},
            "timings_s": {kk: float(v) for kk, v in seen.timings_s.items()},
            "segmentation_info": jsonable(seen.segmentation.info)}, t)

    # -- the end ----------------------------------------------------------------------------

    def close(self, result=None, *, outcome: str | None = None, error: BaseException | str | None = None) -> Path | None:
        """Write the summary (``/remp/summary``), finish the MCAP file and the index.

        outcome: default from ``result`` (a :class:`LoopResult`): ``success``, ``stopped``
        (the loop stopped early and says why) or ``failed``; ``error`` when ``error`` is
        given (an exception or a message); ``aborted`` with neither.  Returns the folder
        (None when nothing was written).  The live view, if any, is its owner's to stop.
        """
        if self.closed:
            return self.dir
        if outcome is None:
            outcome = ("error" if error is not None else "aborted" if result is None else
                       "success" if result.success else "stopped" if result.stopped else "failed")
        err = None if error is None else (f"{type(error).__name__}: {error}" if isinstance(error, BaseException)
                                          else str(error))
        summary: dict[str, Any] = {"outcome": outcome, "steps": self.steps, "actions": self.actions,
                                   "duration_s": round(time.time() - self._t0, 3)}
        if result is not None:
            summary.update(success=bool(result.success), stopped=result.stopped, replans=result.replans,
                           objects={oid: {"position_m": e.position_m, "angle_rad": e.angle_rad}
                                    for oid, e in result.final_errors().items()})
            if getattr(result, "dry_run_commands", None):
                summary["dry_run_commands"] = result.dry_run_commands
        else:
            summary["success"] = None
        if err:
            summary["error"] = err
        if self.failed:
            summary["recording_error"] = self.failed
        summary["recording_s"] = self.cost_s()
        self.print_line(f"session {self.name}: {outcome}, {self.steps} steps, {self.actions} actions"
                        + (f": {err}" if err else ""), "ERROR" if err else "INFO")
        try:
            if result is not None and result.scene is not None and not self.failed:
                self.set_scene(result.scene, final=True)
            self._publish("/remp/summary", summary)
            if self._writer is not None:
                self._writer.close()
            self._sync_file()
        except Exception as e:  # noqa: BLE001
            log.error("session: cannot finish %s: %s", self.path, e)
            self.failed = self.failed or f"finish: {type(e).__name__}: {e}"
        finally:
            self.closed = True
            logging.getLogger("remp_robot").removeHandler(self._log_handler)
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
        self._write_index(outcome, {"success": summary.get("success"), "stopped": summary.get("stopped", ""),
                                    "error": err, "recording_s": summary["recording_s"]})
        return self.dir

    def cost_s(self) -> dict[str, float]:
        """What recording has cost the run so far, in seconds of wall time: ``writer``, spent
        on the run's own threads (encoding, writing, flushing; the loop waits for it) and
        ``arm_frames``, on the arm sampler's thread (beside the loop: it takes a core's time,
        and the interpreter's lock, not the loop's turn)."""
        return {"writer": round(self.busy_s + self._log_handler.busy_s, 4),
                "arm_frames": round(self._arm.busy_s if self._arm is not None else 0.0, 4)}

    def _sync_file(self) -> None:
        if self._fd is not None and self.fsync:
            os.fsync(self._fd)

    def __enter__(self) -> "SessionRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.closed:
            self.close(error=exc if exc is not None else None, outcome=None if exc is not None else "aborted")


def _nothing(step) -> None:
    pass


def _clean(v: Any) -> Any:
    """Plain JSON: :func:`jsonable`, NaN and infinities as null (JSON has neither), anything else as text."""
    v = jsonable(v)
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v if isinstance(v, (str, int, bool)) or v is None else str(v)

