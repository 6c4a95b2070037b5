"""The session's channels: which topic carries which schema.

Images, calibration, transforms, the 3-D scene, image annotations and log lines use
Foxglove's well-known schemas (``foxglove.*``), written and encoded (protobuf) by the
``foxglove-sdk`` message classes, so Foxglove shows them in its panels without plugins.
The rest are ``remp.*`` schemas of this project (JSON messages, described in
``docs/sessions.md``): pydantic models that give the JSON schema stored in the file, the
check of every message written and the parse of every message read.

Sessions written before the SDK (``foxglove.*`` as JSON with base64 images) read too:
see :mod:`remp_robot.session.reader`.
"""
from __future__ import annotations

import json
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

class _Message(BaseModel):
    """A ``remp.*`` message: unknown keys are errors, so the schema cannot drift from
    what the recorder writes (every message is validated before it is written)."""

    model_config = ConfigDict(extra="forbid")


Pose2 = Annotated[list[float], Field(min_length=3, max_length=3,
                                     description="[x, y, theta] in the workspace frame (m, rad)")]


class ObjectError(_Message):
    position_m: float
    angle_rad: float


class SessionStart(_Message):
    """The first message: what was run, with which software."""

    format: str
    name: str
    started: str
    version: str | None = None
    seed: int | None = None
    config: dict[str, Any] | None = None
    workspace: dict[str, float] | None = None
    color_format: str | None = None
    meta: dict[str, Any] | None = None


class FrameInfo(_Message):
    """What a remp-frame/1 holds besides its images."""

    step: int
    depth_scale_m: float
    intrinsics: dict[str, float]
    T_camera_in_workspace: list[list[float]]
    camera: str | None = None
    timestamp: float | None = None
    color_format: str | None = None
    extra: dict[str, Any] | None = None


class PerceivedObjectMsg(_Message):
    polygon: list[list[float]]
    polygon_local: list[list[float]] | None = None
    pose: Pose2
    height_m: float
    color: str | None = None
    area_m2: float | None = None
    bbox_px: list[int] | None = None
    label: int | None = None


class Perception(_Message):
    """The objects perceived in one frame (workspace frame)."""

    step: int
    objects: list[PerceivedObjectMsg]
    segmenter: str | None = None
    grid: dict[str, float] | None = None
    table: dict[str, Any] | None = None
    timings_s: dict[str, float] | None = None
    segmentation_info: dict[str, Any] | None = None


class SceneMsg(_Message):
    """The case the loop solves (remp-scene/1 in ``scene``)."""

    scene: dict[str, Any]
    step: int | None = None
    final: bool | None = None


class PlanMsg(_Message):
    """A plan made at a step (remp-plan/1 in ``plan``), with the seed the loop planned with."""

    step: int
    plan: dict[str, Any]
    seed: int | None = None
    planner: str | None = None
    plan_s: float | None = None


class Command(_Message):
    """One robot or gripper command and what came back, in order."""

    step: int
    seq: int
    command: dict[str, Any]
    result: dict[str, Any]
    action_index: int | None = None


class Action(_Message):
    """The action executed at a step and how it went (its commands also in remp.Command)."""

    step: int
    object: str
    primitive: str
    path: list[list[float]] | None = None
    status: str | None = None
    message: str | None = None
    robot_time_s: float | None = None
    act_s: float | None = None
    commands: int | None = Field(None, ge=0, description="how many remp.Command messages the action sent")


class Step(_Message):
    """Written last for each step: the step is complete once this is on disk."""

    step: int
    state: list[Pose2]
    errors: dict[str, ObjectError]
    timings_s: dict[str, float]
    object_ids: list[str] | None = None
    at_goal: list[bool] | None = None
    tcp_pose_in_base: list[float] | None = None
    planned: bool | None = None
    acted: bool | None = None
    frame_timestamp: float | None = None
    wall_s: float | None = None


class Summary(_Message):
    """The last message: how the run ended."""

    outcome: str
    steps: int
    success: bool | None = None
    actions: int | None = None
    stopped: str | None = None
    replans: int | None = None
    duration_s: float | None = None
    objects: dict[str, ObjectError] | None = None
    error: str | None = None
    recording_error: str | None = None
    dry_run_commands: list[dict[str, Any]] | None = None
    recording_s: dict[str, float] | None = None  # what writing it took the run ("writer", "arm_frames")


class Vacuum(_Message):
    """The gripper's vacuum after a command: asked on or off, and how it came back."""

    step: int
    on: bool
    status: str
    holding: bool = Field(description="the vacuum confirmed a grip (on and ok)")
    channels: list[str] | None = None
    pct: float | None = Field(None, description="% of full vacuum: asked for (a command) or measured (the emulator)")


class RobotDescription(_Message):
    """The arm's URDF (``data``), for Foxglove's 3-D panel (a URDF layer on this topic)."""

    data: str
    name: str | None = None


MODELS: dict[str, type[_Message]] = {
    "remp.SessionStart": SessionStart, "remp.FrameInfo": FrameInfo, "remp.Perception": Perception,
    "remp.Scene": SceneMsg, "remp.Plan": PlanMsg, "remp.Command": Command, "remp.Action": Action,
    "remp.Step": Step, "remp.Summary": Summary, "remp.Vacuum": Vacuum, "remp.RobotDescription": RobotDescription,
}
REMP: dict[str, dict] = {name: {**model.model_json_schema(), "title": name} for name, model in MODELS.items()}

# topic -> schema name
TOPICS: dict[str, str] = {
    "/remp/session": "remp.SessionStart",
    "/camera/color": "foxglove.CompressedImage",
    "/camera/depth": "foxglove.RawImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/camera/info": "remp.FrameInfo",
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/log": "foxglove.Log",
    "/robot_description": "remp.RobotDescription",
    "/remp/vacuum": "remp.Vacuum",
    "/perception/ortho": "foxglove.CompressedImage",
    "/perception/labels": "foxglove.CompressedImage",
    "/perception/annotations": "foxglove.ImageAnnotations",
    "/remp/perception": "remp.Perception",
    "/remp/scene": "remp.Scene",
    "/remp/plan": "remp.Plan",
    "/remp/command": "remp.Command",
    "/remp/action": "remp.Action",
    "/remp/step": "remp.Step",
    "/remp/summary": "remp.Summary",
}


# sessions written before the SDK: foxglove.* in JSON; what changed since
LEGACY_TOPICS: dict[str, str] = {"/camera/depth": "foxglove.CompressedImage", "/tf": "foxglove.FrameTransform"}


def schema_bytes(name: str) -> bytes:
    """The JSON schema of a ``remp.*`` message as stored in the file."""
    return json.dumps(REMP[name], separators=(",", ":")).encode()


class MessageSchemaError(ValueError):
    """A message does not match its channel's schema (a bug in the writer, not user input)."""


def parse_message(topic: str, payload: dict) -> _Message:
    """A ``remp.*`` message as its model (what the reader and the writer's check use)."""
    model = MODELS[TOPICS[topic]]
    try:
        return model.model_validate(payload)
    except ValidationError as e:
        err = e.errors()[0]
        raise MessageSchemaError(f"{topic}: {'.'.join(map(str, err['loc']))}: {err['msg']}") from None


def validate_message(topic: str, payload: dict) -> None:
    """Check a ``remp.*`` message against its model; ``foxglove.*`` messages are built by
    the SDK's classes, which check them."""
    if TOPICS.get(topic, "").startswith("remp."):
        parse_message(topic, payload)
