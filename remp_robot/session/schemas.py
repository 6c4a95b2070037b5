"""JSON schemas of the session's MCAP channels.

Images, calibration, transforms and image annotations use Foxglove's well-known schemas
(``foxglove.*``, JSON message encoding, binary fields base64) so Foxglove Studio shows
them in its Image and 3D panels without plugins; the rest are ``remp.*`` schemas of this
project (plain JSON objects, described in ``docs/sessions.md``): pydantic models that give
both the JSON schema stored in the file and the check of every message written.
"""
from __future__ import annotations

import json
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POINT2 = {"type": "object", "properties": {k: {"type": "number"} for k in "xy"}}
_COLOR = {"type": "object", "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"}}
_NUMS = {"type": "array", "items": {"type": "number"}}

FOXGLOVE: dict[str, dict] = {
    "foxglove.CompressedImage": {
        "title": "foxglove.CompressedImage", "description": "A compressed image", "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "data": {"type": "string", "contentEncoding": "base64"},
                       "format": {"type": "string", "description": "jpeg, png, webp or avif"}}},
    "foxglove.CameraCalibration": {
        "title": "foxglove.CameraCalibration", "description": "Camera calibration parameters", "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "width": {"type": "integer", "minimum": 0}, "height": {"type": "integer", "minimum": 0},
                       "distortion_model": {"type": "string"}, "D": _NUMS,
                       "K": {**_NUMS, "minItems": 9, "maxItems": 9}, "R": {**_NUMS, "minItems": 9, "maxItems": 9},
                       "P": {**_NUMS, "minItems": 12, "maxItems": 12}}},
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform", "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT}},
    "foxglove.ImageAnnotations": {
        "title": "foxglove.ImageAnnotations", "description": "Array of annotations for a 2D image",
        "type": "object",
        "properties": {
            "circles": {"type": "array", "items": {"type": "object"}},
            "points": {"type": "array", "items": {
                "type": "object", "title": "foxglove.PointsAnnotation",
                "properties": {"timestamp": _TIME,
                               "type": {"type": "integer", "description": "0 unknown, 1 points, 2 line loop, "
                                                                          "3 line strip, 4 line list"},
                               "points": {"type": "array", "items": _POINT2}, "outline_color": _COLOR,
                               "outline_colors": {"type": "array", "items": _COLOR}, "fill_color": _COLOR,
                               "thickness": {"type": "number", "minimum": 0}}}},
            "texts": {"type": "array", "items": {
                "type": "object", "title": "foxglove.TextAnnotation",
                "properties": {"timestamp": _TIME, "position": _POINT2, "text": {"type": "string"},
                               "font_size": {"type": "number"}, "text_color": _COLOR,
                               "background_color": _COLOR}}}}},
}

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


MODELS: dict[str, type[_Message]] = {
    "remp.SessionStart": SessionStart, "remp.FrameInfo": FrameInfo, "remp.Perception": Perception,
    "remp.Scene": SceneMsg, "remp.Plan": PlanMsg, "remp.Command": Command, "remp.Action": Action,
    "remp.Step": Step, "remp.Summary": Summary,
}
REMP: dict[str, dict] = {name: {**model.model_json_schema(), "title": name} for name, model in MODELS.items()}

SCHEMAS = {**FOXGLOVE, **REMP}

# topic -> schema name
TOPICS: dict[str, str] = {
    "/remp/session": "remp.SessionStart",
    "/camera/color": "foxglove.CompressedImage",
    "/camera/depth": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/camera/info": "remp.FrameInfo",
    "/tf": "foxglove.FrameTransform",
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


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


class MessageSchemaError(ValueError):
    """A message does not match its channel's schema (a bug in the writer, not user input)."""


def validate_message(topic: str, payload: dict) -> None:
    """Check a ``remp.*`` message against its model; Foxglove messages are not checked."""
    model = MODELS.get(TOPICS[topic])
    if model is None:
        return
    try:
        model.model_validate(payload)
    except ValidationError as e:
        err = e.errors()[0]
        raise MessageSchemaError(f"{topic}: {'.'.join(map(str, err['loc']))}: {err['msg']}") from None
