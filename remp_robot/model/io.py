"""Reading and writing ``remp-scene/1`` and ``remp-plan/1`` files.

Readers check the structure of a document (keys, types, ids, primitives, polygons) and
raise :class:`~remp_robot.errors.SceneFormatError` / :class:`PlanFormatError` with one
line naming the file, the object and the rule.  The geometric rules of a scene (overlap,
footprint off the table) are checked in :mod:`remp_robot.geometry.scene_rules`, which
builds on this reader.  Unknown keys are kept in ``extra`` and written back.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from remp_robot.errors import PlanFormatError, SceneFormatError
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace

SCENE_FORMAT = "remp-scene/1"
PLAN_FORMAT = "remp-plan/1"
MAX_COORD_M = 1e3  # far beyond any table; keeps the geometry away from float overflow
_COLOR = re.compile(r"^#[0-9a-fA-F]{6}$")
_SCENE_KEYS = {"format", "name", "workspace", "objects"}
_OBJECT_KEYS = {"id", "polygon", "height", "primitive", "start", "goal", "color", "mass", "label"}
_ACTION_KEYS = {"object", "primitive", "path", "cost"}
_PLAN_KEYS = {"format", "scene", "planner", "solved", "actions", "plan_time_s", "robot_time_s"}


def read_json(path: Path, error: type[Exception]) -> Any:
    """Parse a JSON file; unreadable or non-JSON files raise ``error`` with one line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read file: {e.__class__.__name__}: {e}") from None
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as e:  # JSONDecodeError, or an int of > 4300 digits
        raise error(f"{path}: not valid JSON: {e}") from None


def _finite(value: Any) -> bool:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # a JSON integer too large for a float, e.g. 10**400
        return False


def _pose(value: Any, where: str, error: type[Exception], bounded: bool = False) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(_finite(v) for v in value):
        raise error(f"{where}: a pose is a list of three finite numbers [x, y, theta], got {_short(value)}")
    if bounded and max(abs(float(v)) for v in value) > MAX_COORD_M:
        raise error(f"{where}: pose {_short(value)} is beyond ±{MAX_COORD_M:g} (m, rad)")
    return np.array(value, dtype=float)


def _short(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _label(value: Any) -> str:
    """An id as text for a one-line message: as is when printable, else quoted (repr)."""
    text = str(value)
    return text if text.isprintable() and text else repr(text)


def _require(d: dict, key: str, where: str, error: type[Exception]) -> Any:
    if key not in d:
        raise error(f"{where}: missing key {key!r}")
    return d[key]


def _primitive(value: Any, where: str, error: type[Exception]) -> Primitive:
    try:
        return Primitive.parse(value if isinstance(value, str) else repr(value))
    except ValueError as e:
        raise error(f"{where}: {e}") from None


def _polygon(value: Any, where: str) -> np.ndarray:
    if (
        not isinstance(value, list)
        or len(value) < 3
        or not all(isinstance(p, (list, tuple)) and len(p) == 2 and all(_finite(c) for c in p) for p in value)
    ):
        raise SceneFormatError(f"{where}: 'polygon' must be a list of at least 3 [x, y] points of finite numbers")
    pts = np.array(value, dtype=float)
    if np.abs(pts).max() > MAX_COORD_M:
        raise SceneFormatError(f"{where}: polygon coordinates beyond ±{MAX_COORD_M:g} m of the object origin")
    if np.allclose(pts[0], pts[-1]) and len(pts) > 3:
        pts = pts[:-1]  # a closed ring written with its first point repeated
    poly = shapely.Polygon(pts)
    if not poly.is_valid:
        reason = shapely.is_valid_reason(poly)
        raise SceneFormatError(f"{where}: polygon is not simple (self-crossing or degenerate: {reason})")
    if poly.area <= 1e-8:
        raise SceneFormatError(f"{where}: polygon area {poly.area:.3g} m^2 is too small for a footprint "
                               f"(it must exceed 1e-8 m^2 = 0.01 mm^2)")
    if not shapely.Polygon(pts).exterior.is_ccw:
        pts = pts[::-1].copy()  # normalise clockwise input to the format's orientation
    return pts


def scene_from_dict(d: Any, source: str = "<scene>") -> Scene:
    """Build a :class:`Scene` from a parsed ``remp-scene/1`` document (structure only)."""
    if not isinstance(d, dict):
        raise SceneFormatError(f"{source}: a remp-scene/1 document is a JSON object")
    fmt = d.get("format")
    if fmt != SCENE_FORMAT:
        raise SceneFormatError(f"{source}: unknown format {_short(fmt)} (expected {SCENE_FORMAT!r})")
    ws = _require(d, "workspace", source, SceneFormatError)
    if not isinstance(ws, dict):
        raise SceneFormatError(f"{source}: 'workspace' must be an object with 'width' and 'depth'")
    width = _require(ws, "width", f"{source}: workspace", SceneFormatError)
    depth = _require(ws, "depth", f"{source}: workspace", SceneFormatError)
    if not (_finite(width) and _finite(depth) and width > 0 and depth > 0):
        raise SceneFormatError(f"{source}: workspace width and depth must be positive numbers")
    raw_objects = _require(d, "objects", source, SceneFormatError)
    if not isinstance(raw_objects, list) or not raw_objects:
        raise SceneFormatError(f"{source}: 'objects' must be a non-empty list")
    name = str(d.get("name", Path(source).stem))
    objects: list[ObjectSpec] = []
    seen: set[str] = set()
    for k, o in enumerate(raw_objects):
        where = f"{source}: object #{k}"
        if not isinstance(o, dict):
            raise SceneFormatError(f"{where}: must be a JSON object")
        oid = _require(o, "id", where, SceneFormatError)
        if not isinstance(oid, (str, int)) or isinstance(oid, bool) or str(oid) == "":
            raise SceneFormatError(f"{where}: 'id' must be a non-empty string")
        oid = str(oid)
        where = f"{source}: object {oid!r}"
        if oid in seen:
            raise SceneFormatError(f"{where}: duplicate id")
        seen.add(oid)
        polygon = _polygon(_require(o, "polygon", where, SceneFormatError), where)
        height = _require(o, "height", where, SceneFormatError)
        if not _finite(height) or height <= 0:
            raise SceneFormatError(f"{where}: 'height' must be a positive number (m), got {_short(height)}")
        primitive = _primitive(_require(o, "primitive", where, SceneFormatError), where, SceneFormatError)
        start = _pose(_require(o, "start", where, SceneFormatError), f"{where}: start", SceneFormatError, True)
        goal = _pose(_require(o, "goal", where, SceneFormatError), f"{where}: goal", SceneFormatError, True)
        color = o.get("color")
        if color is not None and (not isinstance(color, str) or not _COLOR.match(color)):
            raise SceneFormatError(f"{where}: 'color' must look like '#rrggbb', got {_short(color)}")
        mass = o.get("mass")
        if mass is not None and (not _finite(mass) or mass <= 0):
            raise SceneFormatError(f"{where}: 'mass' must be a positive number (kg), got {_short(mass)}")
        label = o.get("label")
        if label is not None and not isinstance(label, str):
            raise SceneFormatError(f"{where}: 'label' must be a string")
        extra = {k2: v for k2, v in o.items() if k2 not in _OBJECT_KEYS}
        objects.append(ObjectSpec(oid, polygon, float(height), primitive, start, goal, color,
                                  None if mass is None else float(mass), label, extra))
    extra = {k: v for k, v in d.items() if k not in _SCENE_KEYS}
    return Scene(name, Workspace(float(width), float(depth)), tuple(objects), extra)


def scene_to_dict(scene: Scene) -> dict:
    objects = []
    for o in scene.objects:
        d: dict[str, Any] = {
            "id": o.id,
            "polygon": [[round(float(x), 6), round(float(y), 6)] for x, y in o.polygon],
            "height": o.height,
            "primitive": o.primitive.value,
            "start": [round(float(v), 6) for v in o.start],
            "goal": [round(float(v), 6) for v in o.goal],
        }
        for key in ("color", "mass", "label"):
            if getattr(o, key) is not None:
                d[key] = getattr(o, key)
        d.update(o.extra)
        objects.append(d)
    out = {"format": SCENE_FORMAT, "name": scene.name,
           "workspace": {"width": scene.workspace.width, "depth": scene.workspace.depth},
           "objects": objects}
    out.update(scene.extra)
    return out


def read_scene_structure(path: str | Path) -> Scene:
    """Read a scene file and check its structure (see :func:`geometry.scene_rules.load_scene`)."""
    return scene_from_dict(read_json(Path(path), SceneFormatError), str(path))


def write_json(path: str | Path, doc: dict) -> None:
    """Write a document atomically (temp file + rename), so a crash never leaves half a file."""
    from remp_robot.model.files import atomic_write

    atomic_write(path, json.dumps(doc, indent=1) + "\n")


def plan_from_dict(d: Any, source: str = "<plan>") -> Plan:
    """Build a :class:`Plan` from a parsed ``remp-plan/1`` document (structure only)."""
    if not isinstance(d, dict):
        raise PlanFormatError(f"{source}: a remp-plan/1 document is a JSON object")
    fmt = d.get("format")
    if fmt != PLAN_FORMAT:
        raise PlanFormatError(f"{source}: unknown format {_short(fmt)} (expected {PLAN_FORMAT!r})")
    raw_actions = _require(d, "actions", source, PlanFormatError)
    if not isinstance(raw_actions, list):
        raise PlanFormatError(f"{source}: 'actions' must be a list")
    actions = []
    for k, a in enumerate(raw_actions):
        where = f"{source}: action {k}"
        if not isinstance(a, dict):
            raise PlanFormatError(f"{where}: must be a JSON object")
        oid = _require(a, "object", where, PlanFormatError)
        if not isinstance(oid, (str, int)) or isinstance(oid, bool):
            raise PlanFormatError(f"{where}: 'object' must be an object id string")
        label = _label(oid)
        primitive = _primitive(_require(a, "primitive", where, PlanFormatError), f"{where} ({label})", PlanFormatError)
        path = _require(a, "path", where, PlanFormatError)
        if not isinstance(path, list) or len(path) < 2:
            raise PlanFormatError(f"{where} ({label}): 'path' must be a list of at least two poses")
        poses = np.array([_pose(p, f"{where} ({label}): path", PlanFormatError) for p in path])
        if primitive is Primitive.PICK_PLACE and len(poses) != 2:
            raise PlanFormatError(f"{where} ({label}): a pick_place path has exactly two poses, got {len(poses)}")
        cost = a.get("cost", 0.0)
        extra = {k2: v for k2, v in a.items() if k2 not in _ACTION_KEYS}
        actions.append(Action(str(oid), primitive, poses, float(cost) if _finite(cost) else 0.0, extra))
    extra = {k: v for k, v in d.items() if k not in _PLAN_KEYS}
    return Plan(
        scene=str(d.get("scene", "")),
        planner=str(d.get("planner", "")),
        solved=d.get("solved") is True,  # a bool true, nothing else
        actions=actions,
        plan_time_s=float(d["plan_time_s"]) if _finite(d.get("plan_time_s")) else 0.0,
        robot_time_s=float(d["robot_time_s"]) if _finite(d.get("robot_time_s")) else 0.0,
        extra=extra,
    )


def read_plan(path: str | Path) -> Plan:
    return plan_from_dict(read_json(Path(path), PlanFormatError), str(path))


def plan_to_dict(plan: Plan) -> dict:
    out: dict[str, Any] = {
        "format": PLAN_FORMAT,
        "scene": plan.scene,
        "planner": plan.planner,
        "solved": bool(plan.solved),
        "actions": [
            {
                "object": a.object_id,
                "primitive": a.primitive.value,
                "path": [[round(float(v), 6) for v in p] for p in a.path],
                "cost": round(float(a.cost), 6),
                **a.extra,
            }
            for a in plan.actions
        ],
        "plan_time_s": round(float(plan.plan_time_s), 4),
        "robot_time_s": round(float(plan.robot_time_s), 3),
    }
    out.update(plan.extra)
    return out
