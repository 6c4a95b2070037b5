"""Foxglove messages of a loop run, built with the ``foxglove-sdk`` message classes.

Pure functions from the loop's values (frames, perceived objects, the case, plans) to
:mod:`foxglove.messages` objects; :mod:`remp_robot.session.feed` sends them to the
session file and the live view.  Frames (Foxglove ``frame_id``):

- ``world``: the robot base's floor frame (``world -> base`` is the identity here);
- ``base``: the UR5e base; ``workspace``: the table's frame (``cell.workspace_in_base``);
- ``camera``: the camera's optical frame (x right, y down, z forward), from the frame's
  ``T_camera_in_workspace``;
- ``ortho``: the top-down perception grid (an image frame, for the annotations only).
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from foxglove.messages import (
    CameraCalibration,
    Color,
    CompressedImage,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    ImageAnnotations,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point2,
    Point3,
    PointsAnnotation,
    PointsAnnotationType,
    Pose,
    Quaternion,
    RawImage,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    TextAnnotation,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from remp_robot.model.transform import matrix_to_quat_xyzw

ARC_POINTS = 17  # points on a pick-n-place arc
ARC_LIFT_M = 0.08  # the arc's height over the objects (drawing only: the real lift is the executor's)


def stamp(t_ns: int) -> Timestamp:
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def hex_color(c: str | None, a: float = 1.0) -> Color:
    """``#rrggbb`` (None: grey) as a Foxglove colour."""
    if not c or len(c) != 7 or not c.startswith("#"):
        return Color(r=0.6, g=0.6, b=0.6, a=a)
    return Color(r=int(c[1:3], 16) / 255, g=int(c[3:5], 16) / 255, b=int(c[5:7], 16) / 255, a=a)


def _yaw_quat(theta: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def transform(parent: str, child: str, T: np.ndarray, t_ns: int) -> FrameTransform:
    """``T``: 4x4, the child frame in the parent frame."""
    return transforms([(parent, child, T)], t_ns)[0]


def transforms(frames: Iterable[tuple[str, str, np.ndarray]], t_ns: int) -> list[FrameTransform]:
    """``(parent, child, T)`` each as a :class:`FrameTransform`.  The rotations are converted
    in one batch: the arm's frames are sent 25 times a second, and one conversion per frame
    cost the run more than the rest of the recording."""
    frames = list(frames)
    if not frames:
        return []
    Ts = np.asarray([T for _, _, T in frames], float).reshape(-1, 4, 4)
    quats = matrix_to_quat_xyzw(Ts[:, :3, :3]).reshape(-1, 4).tolist()
    ts = stamp(t_ns)
    return [FrameTransform(timestamp=ts, parent_frame_id=p, child_frame_id=c,
                           translation=Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                           rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
            for (p, c, _), T, q in zip(frames, Ts, quats)]


def workspace_in_base(xyz_yaw: Iterable[float]) -> np.ndarray:
    x, y, z, yaw = (float(v) for v in xyz_yaw)
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def cell_transforms(ws_in_base: Iterable[float], T_camera_in_workspace: np.ndarray | None, t_ns: int,
                    links: list[tuple[str, str, np.ndarray]] = ()) -> FrameTransforms:
    """world -> base -> workspace (and -> camera when the camera's pose is known); ``links``:
    further ``(parent, child, T)`` (the arm's chain)."""
    frames = [("world", "base", np.eye(4)), ("base", "workspace", workspace_in_base(ws_in_base))]
    if T_camera_in_workspace is not None:
        frames.append(("workspace", "camera", T_camera_in_workspace))
    frames.extend(links)
    return FrameTransforms(transforms=transforms(frames, t_ns))


# -- images -------------------------------------------------------------------------------

def compressed_image(data: bytes, fmt: str, frame_id: str, t_ns: int) -> CompressedImage:
    return CompressedImage(timestamp=stamp(t_ns), frame_id=frame_id, data=data, format=fmt)


def depth_image(depth_raw: np.ndarray, t_ns: int, frame_id: str = "camera") -> RawImage:
    """The depth as the camera gave it: ``16UC1`` in the camera's depth units (``FrameInfo.depth_scale_m``)."""
    d = np.ascontiguousarray(depth_raw, dtype="<u2")
    h, w = d.shape
    return RawImage(timestamp=stamp(t_ns), frame_id=frame_id, width=w, height=h, encoding="16UC1", step=2 * w,
                    data=d.tobytes())


def calibration(intrinsics, t_ns: int, frame_id: str = "camera") -> CameraCalibration:
    ki = intrinsics
    return CameraCalibration(
        timestamp=stamp(t_ns), frame_id=frame_id, width=int(ki.width), height=int(ki.height),
        distortion_model="plumb_bob", D=[0.0] * 5, K=[ki.fx, 0.0, ki.cx, 0.0, ki.fy, ki.cy, 0.0, 0.0, 1.0],
        R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], P=[ki.fx, 0.0, ki.cx, 0.0, 0.0, ki.fy, ki.cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def perceived_outlines(objects, grid, t_ns: int, names: list[str] | None = None) -> ImageAnnotations:
    """The perceived outlines over the top-down view (``/perception/ortho``): each filled
    in its seen colour, labelled with its id when known (``names``) and its height."""
    white = Color(r=1.0, g=1.0, b=1.0, a=1.0)
    points, texts = [], []
    for i, o in enumerate(objects):
        uv = grid.to_image(np.asarray(o.polygon)) + 0.5  # Foxglove: (0, 0) is the top-left pixel's corner
        points.append(PointsAnnotation(timestamp=stamp(t_ns), type=PointsAnnotationType.LineLoop,
                                       points=[Point2(x=float(u), y=float(v)) for u, v in uv],
                                       outline_color=white, fill_color=hex_color(o.color, 0.35), thickness=1.5))
        c = grid.to_image(np.asarray(o.pose[:2])) + 0.5
        label = names[i] if names and i < len(names) and names[i] else f"#{i}"
        texts.append(TextAnnotation(timestamp=stamp(t_ns), position=Point2(x=float(c[0]), y=float(c[1])),
                                    text=f"{label} {o.height_m * 1e3:.0f} mm", font_size=10.0, text_color=white,
                                    background_color=Color(r=0.0, g=0.0, b=0.0, a=0.6)))
    return ImageAnnotations(timestamp=stamp(t_ns), points=points, texts=texts)


# -- the 3-D scene --------------------------------------------------------------------------

def _triangulate(polygon: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (vertex indices) covering a simple polygon, non-convex ones too."""
    import shapely

    poly = shapely.Polygon(polygon)
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
    index = {(round(float(x), 9), round(float(y), 9)): k for k, (x, y) in enumerate(polygon)}
    out = []
    for t in tris:
        ks = [index.get((round(x, 9), round(y, 9))) for x, y in list(t.exterior.coords)[:3]]
        if None not in ks:
            out.append(tuple(ks))
    return out


def prism(polygon: np.ndarray, height: float, color: Color) -> TriangleListPrimitive:
    """An extruded polygon (object frame) standing on z = 0: top face and sides."""
    P = np.asarray(polygon, float)
    n = len(P)
    pts: list[Point3] = []
    top = [Point3(x=float(x), y=float(y), z=float(height)) for x, y in P]
    for a, b, c in _triangulate(P):
        pts += [top[a], top[b], top[c]]
    for k in range(n):
        x0, y0 = P[k]
        x1, y1 = P[(k + 1) % n]
        lo0, lo1 = Point3(x=float(x0), y=float(y0), z=0.0), Point3(x=float(x1), y=float(y1), z=0.0)
        hi0, hi1 = top[k], top[(k + 1) % n]
        pts += [lo0, lo1, hi1, lo0, hi1, hi0]
    return TriangleListPrimitive(pose=_pose(0.0, 0.0, 0.0), points=pts, color=color)


def outline(polygon: np.ndarray, z: float, color: Color, thickness: float = 2.0) -> LinePrimitive:
    pts = [Point3(x=float(x), y=float(y), z=float(z)) for x, y in np.asarray(polygon, float)]
    return LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=_pose(0.0, 0.0, 0.0), thickness=thickness,
                         scale_invariant=True, points=pts, color=color)


def _pose(x: float, y: float, theta: float, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)), orientation=_yaw_quat(float(theta)))


def _entity(eid: str, t_ns: int, frame_id: str = "workspace", **prims) -> SceneEntity:
    return SceneEntity(timestamp=stamp(t_ns), frame_id=frame_id, id=eid, **prims)


def object_entity(o, pose, t_ns: int, *, ghost: bool = False, at_goal: bool | None = None) -> SceneEntity:
    """An object as an extruded prism in its own colour with its id over it; ``ghost``:
    its goal, see-through with an outline."""
    x, y, th = (float(v) for v in pose)
    P = np.asarray(o.polygon, float)
    c, s = math.cos(th), math.sin(th)
    W = P @ np.array([[c, s], [-s, c]]) + (x, y)  # the footprint in the workspace frame
    color = hex_color(o.color, 0.25 if ghost else 0.95)
    h = float(o.height)
    if ghost:
        return _entity(f"goal/{o.id}", t_ns, lines=[outline(W, 0.001, hex_color(o.color, 0.9)),
                                                    outline(W, h, hex_color(o.color, 0.6), 1.0)],
                       triangles=[prism(W, h, color)],
                       texts=[TextPrimitive(pose=_pose(x, y, 0.0, 0.002), billboard=True, font_size=12.0,
                                            scale_invariant=True, color=hex_color(o.color, 0.9),
                                            text=f"goal {o.id}")])
    label = o.id + ("" if at_goal is None else " ✓" if at_goal else "")
    return _entity(f"object/{o.id}", t_ns, triangles=[prism(W, h, color)],
                   lines=[outline(W, h + 0.0005, Color(r=0.1, g=0.1, b=0.1, a=1.0), 1.5)],
                   texts=[TextPrimitive(pose=_pose(x, y, 0.0, h + 0.02), billboard=True, font_size=14.0,
                                        scale_invariant=True, color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text=label)])


def table_entities(width: float, depth: float, fence_margin_m: float, fence_max_z_m: float, t_ns: int
                   ) -> list[SceneEntity]:
    """The table top (a thin slab under z = 0) and the fence box around the TCP's reach."""
    table = _entity("table", t_ns, cubes=[CubePrimitive(pose=_pose(width / 2, depth / 2, 0.0, -0.005),
                                                        size=Vector3(x=width, y=depth, z=0.01),
                                                        color=Color(r=0.82, g=0.8, b=0.76, a=1.0))])
    m, z = fence_margin_m, fence_max_z_m
    x0, y0, x1, y1 = -m, -m, width + m, depth + m
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    pts = []
    for zz in (0.0, z):
        for k in range(4):
            pts += [corners[k] + (zz,), corners[(k + 1) % 4] + (zz,)]
    for cx, cy in corners:
        pts += [(cx, cy, 0.0), (cx, cy, z)]
    fence = _entity("fence", t_ns, lines=[LinePrimitive(
        type=LinePrimitiveLineType.LineList, pose=_pose(0, 0, 0), thickness=1.5, scale_invariant=True,
        points=[Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in pts],
        color=Color(r=1.0, g=0.55, b=0.0, a=0.9))],
        texts=[TextPrimitive(pose=_pose(x0, y0, 0.0, z), billboard=True, font_size=12.0, scale_invariant=True,
                             color=Color(r=1.0, g=0.55, b=0.0, a=1.0), text="fence")])
    return [table, fence]


def action_path(o, action, k: int, t_ns: int, *, next_: bool = False) -> SceneEntity:
    """A planned action: a push as a line strip along its waypoints (on the table), a
    pick-n-place as an arc from its start to its end over the objects."""
    path = np.asarray(action.path, float)
    color = hex_color(o.color, 1.0 if next_ else 0.7)
    h = float(o.height)
    if getattr(action.primitive, "value", action.primitive) == "push":
        pts = [Point3(x=float(x), y=float(y), z=h + 0.003) for x, y, _ in path]
    else:
        a, b = path[0, :2], path[-1, :2]
        s = np.linspace(0.0, 1.0, ARC_POINTS)
        xy = a + np.outer(s, b - a)
        z = h + 4 * ARC_LIFT_M * s * (1 - s)
        pts = [Point3(x=float(x), y=float(y), z=float(zz)) for (x, y), zz in zip(xy, z)]
    end = path[-1]
    return _entity(f"plan/{k}", t_ns, lines=[LinePrimitive(
        type=LinePrimitiveLineType.LineStrip, pose=_pose(0, 0, 0), thickness=4.0 if next_ else 2.0,
        scale_invariant=True, points=pts, color=color)],
        texts=[TextPrimitive(pose=_pose(end[0], end[1], 0.0, h + 0.01), billboard=True, font_size=11.0,
                             scale_invariant=True, color=color, text=f"{k + 1}: {action.object_id}")])


def scene_update(scene, state, t_ns: int, *, at_goal: list[bool] | None = None, actions=(),
                 first_index: int = 0, fixed: list[SceneEntity] = ()) -> SceneUpdate:
    """The objects where they were seen (``state``, the case's order), their goals as
    ghosts, and the planned ``actions`` as paths (the first is the next one, drawn bold);
    ``fixed``: entities sent along (the table, the fence)."""
    by_id = {o.id: o for o in scene.objects}
    ents = list(fixed)
    for i, o in enumerate(scene.objects):
        ents.append(object_entity(o, state[i], t_ns, at_goal=None if at_goal is None else bool(at_goal[i])))
        ents.append(object_entity(o, o.goal, t_ns, ghost=True))
    for j, a in enumerate(actions):
        if a.object_id in by_id:
            ents.append(action_path(by_id[a.object_id], a, first_index + j, t_ns, next_=j == 0))
    # the whole scene each time: the last plan's paths go (deletions apply before entities)
    return SceneUpdate(deletions=[SceneEntityDeletion(timestamp=stamp(t_ns), type=SceneEntityDeletionType.All)],
                       entities=ents)


LEVELS = {"DEBUG": LogLevel.Debug, "INFO": LogLevel.Info, "WARNING": LogLevel.Warning, "ERROR": LogLevel.Error,
          "CRITICAL": LogLevel.Fatal}


def log_line(text: str, t_ns: int, *, level: str = "INFO", name: str = "remp-robot", file: str = "",
             line: int = 0) -> Log:
    return Log(timestamp=stamp(t_ns), level=LEVELS.get(level, LogLevel.Info), message=text, name=name,
               file=file, line=int(line))
