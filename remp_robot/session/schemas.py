"""JSON schemas of the session's MCAP channels.

Images, calibration, transforms and image annotations use Foxglove's well-known schemas
(``foxglove.*``, JSON message encoding, binary fields base64) so Foxglove Studio shows
them in its Image and 3D panels without plugins; the rest are ``remp.*`` schemas of this
project (plain JSON objects, described in ``docs/sessions.md``).
"""
from __future__ import annotations

import json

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

_POSE = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
         "description": "[x, y, theta] in the workspace frame (m, rad)"}
_ERR = {"type": "object", "additionalProperties": {
    "type": "object", "properties": {"position_m": {"type": "number"}, "angle_rad": {"type": "number"}}}}


def _obj(title: str, description: str, props: dict, required: list[str]) -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props,
            "required": required}


REMP: dict[str, dict] = {
    "remp.SessionStart": _obj("remp.SessionStart", "The first message: what was run, with which software",
                              {"format": {"type": "string"}, "name": {"type": "string"},
                               "started": {"type": "string"}, "version": {"type": "string"},
                               "seed": {"type": "integer"}, "config": {"type": "object"},
                               "workspace": {"type": "object"}, "meta": {"type": "object"}},
                              ["format", "name", "started"]),
    "remp.FrameInfo": _obj("remp.FrameInfo", "What a remp-frame/1 holds besides its images",
                           {"step": {"type": "integer"}, "depth_scale_m": {"type": "number"},
                            "camera": {"type": "string"}, "timestamp": {"type": "number"},
                            "intrinsics": {"type": "object"}, "T_camera_in_workspace": {"type": "array"},
                            "color_format": {"type": "string"}, "extra": {"type": "object"}},
                           ["step", "depth_scale_m", "intrinsics", "T_camera_in_workspace"]),
    "remp.Perception": _obj("remp.Perception", "The objects perceived in one frame (workspace frame)",
                            {"step": {"type": "integer"}, "segmenter": {"type": "string"},
                             "grid": {"type": "object"}, "table": {"type": "object"},
                             "timings_s": {"type": "object"},
                             "objects": {"type": "array", "items": {"type": "object", "properties": {
                                 "polygon": {"type": "array"}, "polygon_local": {"type": "array"},
                                 "pose": _POSE, "height_m": {"type": "number"}, "color": {"type": "string"},
                                 "area_m2": {"type": "number"}, "bbox_px": {"type": "array"},
                                 "label": {"type": "integer"}}}}},
                            ["step", "objects"]),
    "remp.Scene": _obj("remp.Scene", "The case the loop solves (remp-scene/1 in `scene`)",
                       {"step": {"type": "integer"}, "final": {"type": "boolean"}, "scene": {"type": "object"}},
                       ["scene"]),
    "remp.Plan": _obj("remp.Plan", "A plan made at a step (remp-plan/1 in `plan`)",
                      {"step": {"type": "integer"}, "seed": {"type": "integer"}, "planner": {"type": "string"},
                       "plan_s": {"type": "number"}, "plan": {"type": "object"}},
                      ["step", "plan"]),
    "remp.Command": _obj("remp.Command", "One robot or gripper command and what came back, in order",
                         {"step": {"type": "integer"}, "action_index": {"type": "integer"},
                          "seq": {"type": "integer"}, "command": {"type": "object"}, "result": {"type": "object"}},
                         ["step", "seq", "command", "result"]),
    "remp.Action": _obj("remp.Action", "The action executed at a step and how it went (commands in remp.Command)",
                        {"step": {"type": "integer"}, "object": {"type": "string"},
                         "primitive": {"type": "string"}, "path": {"type": "array"},
                         "status": {"type": "string"}, "message": {"type": "string"},
                         "robot_time_s": {"type": "number"}, "act_s": {"type": "number"}},
                        ["step", "object", "primitive"]),
    "remp.Step": _obj("remp.Step", "Written last for each step: the step is complete once this is on disk",
                      {"step": {"type": "integer"}, "object_ids": {"type": "array", "items": {"type": "string"}},
                       "state": {"type": "array", "items": _POSE}, "errors": _ERR,
                       "at_goal": {"type": "array", "items": {"type": "boolean"}},
                       "timings_s": {"type": "object"}, "tcp_pose_in_base": {"type": "array"},
                       "planned": {"type": "boolean"}, "acted": {"type": "boolean"}},
                      ["step", "state", "errors", "timings_s"]),
    "remp.Summary": _obj("remp.Summary", "The last message: how the run ended",
                         {"outcome": {"type": "string"}, "success": {"type": ["boolean", "null"]},
                          "actions": {"type": "integer"}, "steps": {"type": "integer"},
                          "stopped": {"type": "string"}, "replans": {"type": "integer"},
                          "duration_s": {"type": "number"}, "objects": _ERR, "error": {"type": "string"}},
                         ["outcome", "steps"]),
}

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
