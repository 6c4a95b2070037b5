"""Read a session back: steps with their frames, perception, plans and commands.

The reader takes the MCAP records one by one (a chunk as a whole: the recorder finishes
one after each step), so a file cut off anywhere — a run killed mid-step, a disk that
filled up — reads up to its last whole record; only steps whose ``/remp/step`` message
was written count.  Sessions written before the SDK (no chunks, ``foxglove.*`` in JSON)
read alike.  A file
with nothing usable (missing, not MCAP, no session start record) raises
:class:`~remp_robot.session.SessionFormatError`, an :class:`InputError`.
"""
from __future__ import annotations

import base64
import io
import json
import logging
import tempfile
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.session import INDEX_NAME, MCAP_NAME, SESSION_FORMAT, SessionFormatError
from remp_robot.session.schemas import (TOPICS, Action, Command, FrameInfo, Perception, PlanMsg, SceneMsg, SessionStart,
                                        Step, Summary, parse_message)

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"


def decode_image(data: bytes, *, unchanged: bool = False) -> np.ndarray:
    """PNG/JPEG bytes to RGB uint8 ``(H, W, 3)``, or with ``unchanged`` the stored array
    (a 16-bit depth or label image)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED if unchanged else cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("not a decodable image")
    return img if unchanged else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@dataclass
class RecordedStep:
    """One complete step of a session: its messages as their :mod:`~.schemas` models (the
    ``remp.Step`` that completed it, and what came before it).  Images are decoded when
    first asked for."""

    step_msg: Step
    perception: Perception | None = None
    plan_msg: PlanMsg | None = None
    action: Action | None = None
    commands: list[Command] = field(default_factory=list)
    frame_info: FrameInfo | None = None
    images: dict[str, tuple[str, bytes]] = field(default_factory=dict)  # topic -> (format, bytes)

    @property
    def index(self) -> int:
        return self.step_msg.step

    @property
    def object_ids(self) -> list[str]:
        return self.step_msg.object_ids or []

    @cached_property
    def state(self) -> np.ndarray:
        """``(n, 3)`` observed poses, in :attr:`object_ids` order."""
        return np.array(self.step_msg.state, dtype=float).reshape(-1, 3)

    @cached_property
    def plan(self):
        """The :class:`~remp_robot.model.plan.Plan` made at this step, or None."""
        from remp_robot.model.io import plan_from_dict

        return None if self.plan_msg is None else plan_from_dict(self.plan_msg.plan, f"step {self.index} plan")

    @property
    def perceived_poses(self) -> np.ndarray:
        """``(m, 3)`` canonical poses of the objects perceived at this step (label order)."""
        objs = self.perception.objects if self.perception else []
        return np.array([o.pose for o in objs], dtype=float).reshape(-1, 3)

    @cached_property
    def frame(self):
        """The camera frame as a :class:`~remp_robot.model.frame.Frame`."""
        from remp_robot.model.frame import Frame, Intrinsics

        if self.frame_info is None or "/camera/color" not in self.images or "/camera/depth" not in self.images:
            raise SessionFormatError(f"step {self.index}: the frame was not recorded")
        info = self.frame_info
        try:
            color = decode_image(self.images["/camera/color"][1])
            depth = decode_depth(*self.images["/camera/depth"])
        except ValueError as e:
            raise SessionFormatError(f"step {self.index}: camera image: {e}") from None
        if depth.dtype != np.uint16 or depth.ndim != 2:
            raise SessionFormatError(f"step {self.index}: the depth image is not 16-bit single-channel")
        ki = info.intrinsics
        k = Intrinsics(int(ki["width"]), int(ki["height"]), ki["fx"], ki["fy"], ki["cx"], ki["cy"])
        return Frame(color=color, depth_raw=depth, depth_scale_m=info.depth_scale_m, intrinsics=k,
                     timestamp=info.timestamp or 0.0, camera=info.camera or "",
                     T_camera_in_workspace=np.asarray(info.T_camera_in_workspace, dtype=float),
                     extra=dict(info.extra or {}))

    @property
    def ortho_color(self) -> np.ndarray | None:
        """The top-down colour view the loop perceived on (RGB, rows x cols)."""
        return decode_image(self.images["/perception/ortho"][1]) if "/perception/ortho" in self.images else None

    @property
    def labels(self) -> np.ndarray | None:
        """The segmenter's labels over the ortho grid (0 = no object)."""
        if "/perception/labels" in self.images:
            return decode_image(self.images["/perception/labels"][1], unchanged=True).astype(np.int32)
        return None


@dataclass
class Session:
    """A session read back.  ``truncated``: the file ends without the MCAP footer (the run
    was killed, or the file was cut); ``partial_step``: the index of a step whose messages
    were cut off (not in :attr:`steps`)."""

    path: Path
    start: SessionStart
    attachments: dict[str, bytes]
    steps: list[RecordedStep]
    summary: Summary | None
    scenes: list[SceneMsg]
    truncated: bool
    partial_step: int | None = None
    note: str = ""
    index: dict | None = None

    @property
    def name(self) -> str:
        return self.start.name

    @property
    def outcome(self) -> str:
        """``success`` / ``failed`` / ``stopped`` / ``error`` / ``aborted`` from the summary,
        else ``interrupted`` (no summary: the run never closed its session)."""
        return self.summary.outcome if self.summary else "interrupted"

    @property
    def duration_s(self) -> float | None:
        if self.summary and self.summary.duration_s is not None:
            return self.summary.duration_s
        return (self.steps[-1].step_msg.wall_s or None) if self.steps else None

    @property
    def actions(self) -> int:
        return sum(1 for s in self.steps if s.action is not None and s.action.status is not None)

    @property
    def config(self) -> Config:
        """The run's config (the ``config.yaml`` attachment, else the start message's copy)."""
        import yaml

        data = None
        if "config.yaml" in self.attachments:
            try:
                data = yaml.safe_load(self.attachments["config.yaml"].decode("utf-8"))
            except (UnicodeDecodeError, yaml.YAMLError):
                data = None
        if not isinstance(data, dict):
            data = self.start.config or {}
        try:
            return Config.model_validate(data)
        except Exception as e:  # noqa: BLE001 - a config from another version
            raise SessionFormatError(f"{self.path}: the recorded config does not load here: "
                                     f"{str(e).splitlines()[0]}") from None

    @property
    def scene(self):
        """The case the loop solved (the last ``/remp/scene``), or None."""
        from remp_robot.model.io import scene_from_dict

        if not self.scenes:
            return None
        return scene_from_dict(self.scenes[-1].scene, f"{self.path} scene")

    @property
    def declared(self):
        """The case file the run was given (``--scene``), or None."""
        from remp_robot.model.io import scene_from_dict

        data = self.attachments.get("declared_scene.json")
        if data is None:
            return None
        return scene_from_dict(json.loads(data), f"{self.path} declared_scene.json")

    @property
    def workspace(self):
        from remp_robot.model.scene import Workspace

        ws = self.start.workspace
        if ws:
            return Workspace(ws["width"], ws["depth"])
        sc = self.scene or self.declared
        return sc.workspace if sc is not None else None

    def goal_view(self):
        """The goal photo as an :class:`OrthoView` (None if it was not recorded)."""
        from remp_robot.perception.goal_photo import read_goal_photo

        if "goal.png" not in self.attachments:
            return None
        with tempfile.TemporaryDirectory(prefix="remp-goal-") as tmp:
            (Path(tmp) / "goal.png").write_bytes(self.attachments["goal.png"])
            if "goal.height.png" in self.attachments:
                (Path(tmp) / "goal.height.png").write_bytes(self.attachments["goal.height.png"])
            view, _, _ = read_goal_photo(Path(tmp) / "goal.png")
        return view


class _Decoders:
    """Each channel's decoder, from the schema stored in the file: ``foxglove.*`` in
    protobuf (the SDK's schemas: their descriptor sets are in the file) as protobuf
    messages; ``remp.*`` JSON as its pydantic model (:func:`parse_message`); old
    sessions' JSON-encoded ``foxglove.*`` as plain JSON."""

    def __init__(self) -> None:
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, tuple[str, Any]] = {}  # id -> (topic, decode)

    def add_channel(self, rec) -> None:
        sch = self.schemas.get(rec.schema_id)
        if rec.message_encoding == "protobuf" and sch is not None:
            cls = protobuf_class(sch.name, sch.data)
            self.channels[rec.id] = (rec.topic, cls.FromString)
        elif rec.message_encoding == "json" and TOPICS.get(rec.topic, "").startswith("remp."):
            topic = rec.topic
            self.channels[rec.id] = (topic, lambda b: parse_message(topic, json.loads(b)))
        else:
            self.channels[rec.id] = (rec.topic, json.loads)

    def decode(self, rec) -> tuple[str, Any]:
        if rec.channel_id not in self.channels:
            raise ValueError(f"message on unknown channel {rec.channel_id}")
        topic, fn = self.channels[rec.channel_id]
        return topic, fn(rec.data)


def protobuf_class(name: str, descriptor_set: bytes):
    """The protobuf message class of a schema stored in an MCAP file (a FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    key = (name, descriptor_set)
    if key not in _PROTO_CLASSES:
        pool = descriptor_pool.DescriptorPool()
        for fd in descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file:
            pool.Add(fd)
        _PROTO_CLASSES[key] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return _PROTO_CLASSES[key]


_PROTO_CLASSES: dict[tuple[str, bytes], Any] = {}


def _messages(data: bytes, notes: list[str], done: dict) -> Iterator[tuple[str, Any, int]]:
    """``(kind, value, log_time)``: ("message", (topic, decoded)), ("attachment", (name, bytes)).
    Appends a note and stops at a cut-off or unreadable record (mcap reads the records one
    by one, and a chunk whole once it is all there, so what came before it is kept)."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Attachment, Channel, DataEnd, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    dec = _Decoders()
    try:
        for rec in StreamReader(io.BytesIO(data)).records:
            if isinstance(rec, Schema):
                dec.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                dec.add_channel(rec)
            elif isinstance(rec, Message):
                yield "message", dec.decode(rec), rec.log_time
            elif isinstance(rec, Attachment):
                yield "attachment", (rec.name, bytes(rec.data)), rec.log_time
            elif isinstance(rec, (DataEnd, Footer)):
                done["finished"] = True
                return
    except EndOfFile:
        notes.append("the file ends in a record or without a footer")
    except Exception as e:  # noqa: BLE001 - struct, JSON, protobuf, a message off its model: unreadable
        notes.append(f"unreadable record: {type(e).__name__}: {e}")


def _image(msg: Any) -> tuple[str, bytes]:
    """``(format, bytes)`` of a CompressedImage (protobuf), a RawImage (``16UC1:WxH``) or an
    old session's JSON CompressedImage (base64 data)."""
    if isinstance(msg, dict):
        return str(msg.get("format", "")), base64.b64decode(msg["data"])
    if hasattr(msg, "encoding"):  # foxglove.RawImage
        if msg.encoding != "16UC1":
            raise ValueError(f"raw image encoding {msg.encoding!r}, 16UC1 expected")
        return f"16UC1:{msg.width}x{msg.height}", bytes(msg.data)
    return str(msg.format), bytes(msg.data)


def decode_depth(fmt: str, data: bytes) -> np.ndarray:
    """A recorded depth image as ``uint16 (H, W)``: a RawImage ``16UC1`` or an old 16-bit PNG."""
    if fmt.startswith("16UC1:"):
        w, h = (int(v) for v in fmt.split(":", 1)[1].split("x"))
        return np.frombuffer(data, dtype="<u2").reshape(h, w).astype(np.uint16)
    return decode_image(data, unchanged=True)


_IMAGES = ("/camera/color", "/camera/depth", "/perception/ortho", "/perception/labels")
# the messages of a step before its remp.Step, by the RecordedStep field they fill
_STEP_PARTS = {FrameInfo: "frame_info", Perception: "perception", PlanMsg: "plan_msg", Action: "action"}


def read_session(session: str | Path) -> Session:
    """Read a session folder (or its ``session.mcap``)."""
    path = Path(session) / MCAP_NAME if Path(session).is_dir() else Path(session)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SessionFormatError(f"{session}: no session here (no {MCAP_NAME})") from None
    except OSError as e:
        raise SessionFormatError(f"{path}: cannot read: {e}") from None
    if not data.startswith(MAGIC):
        raise SessionFormatError(f"{path}: not an MCAP file (no MCAP magic at the start)")
    notes: list[str] = []
    start: SessionStart | None = None
    attachments: dict[str, bytes] = {}
    summary: Summary | None = None
    scenes: list[SceneMsg] = []
    pending: dict[str, Any] = {"images": {}, "commands": []}
    steps: list[RecordedStep] = []
    done = {"finished": False}
    for kind, value, t in _messages(data, notes, done):
        if kind == "attachment":
            attachments[value[0]] = value[1]
            continue
        topic, msg = value
        if topic in _IMAGES:
            try:
                pending["images"][topic] = _image(msg)
            except (KeyError, ValueError, TypeError) as e:
                notes.append(f"{topic}: bad image message: {e}")
                break
        elif type(msg) in _STEP_PARTS:
            pending[_STEP_PARTS[type(msg)]] = msg
        elif isinstance(msg, Command):
            pending["commands"].append(msg)
        elif isinstance(msg, Step):
            steps.append(RecordedStep(step_msg=msg, **pending))
            pending = {"images": {}, "commands": []}
        elif isinstance(msg, SessionStart):
            start = msg
        elif isinstance(msg, SceneMsg):
            scenes.append(msg)
        elif isinstance(msg, Summary):
            summary = msg
        # else: the viewer's channels (scene, transforms, log, vacuum ...): nothing the reader needs
    if start is None or start.format != SESSION_FORMAT:
        why = f" ({notes[0]})" if notes else ""
        raise SessionFormatError(f"{path}: not a readable {SESSION_FORMAT} recording: no session start record{why}")
    info = pending.get("frame_info")
    partial = (info.step if info else len(steps)) if info or pending["images"] else None
    truncated = not done["finished"]
    if notes:
        log.info("%s: %s", path, "; ".join(notes))
    return Session(path, start, attachments, steps, summary, scenes, truncated, partial, "; ".join(notes),
                   read_index(path.parent))


def read_index(folder: Path) -> Any:
    """The folder's ``session.json`` parsed, None when there is none or it does not parse."""
    try:
        return json.loads((folder / INDEX_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


@dataclass
class SessionListing:
    path: Path
    name: str
    started: str | None
    outcome: str
    steps: int
    actions: int
    duration_s: float | None
    error: str = ""

    def to_json(self) -> dict:
        return {k: str(v) if k == "path" else v for k, v in asdict(self).items() if k != "error" or v}


def pid_alive(pid: Any, host: Any) -> bool:
    """Whether the process ``pid`` on ``host`` lives (True when it cannot tell: another host)."""
    import os
    import socket

    if not isinstance(pid, int) or host != socket.gethostname():
        return True  # cannot tell: trust the index
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # alive, another user's
    return True


def list_sessions(root: str | Path) -> list[SessionListing]:
    """Every session folder under ``root`` (itself, its children, their children), oldest
    first: from ``session.json`` when there is one, else by reading the MCAP file.  A
    ``running`` index whose process is gone reads as ``interrupted``."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: no such folder")
    found: list[Path] = []
    for d in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        if (d / MCAP_NAME).exists() or (d / INDEX_NAME).exists():
            found.append(d)
        elif d != root:
            found.extend(sorted(p for p in d.iterdir() if p.is_dir() and (p / MCAP_NAME).exists()))
    out = []
    for d in found:
        idx = read_index(d)
        if isinstance(idx, dict) and idx.get("format") == SESSION_FORMAT:
            outcome = str(idx.get("outcome", "?"))
            if outcome == "running" and not pid_alive(idx.get("pid"), idx.get("host")):
                outcome = "interrupted"
            out.append(SessionListing(d, str(idx.get("name", d.name)), idx.get("started"), outcome,
                                      int(idx.get("steps", 0)), int(idx.get("actions", 0)), idx.get("duration_s")))
            continue
        try:
            s = read_session(d)
            out.append(SessionListing(d, s.name, s.start.started, s.outcome, len(s.steps), s.actions,
                                      s.duration_s))
        except InputError as e:
            out.append(SessionListing(d, d.name, None, "unreadable", 0, 0, None, str(e)))
    out.sort(key=lambda s: (s.started or "", str(s.path)))
    return out
