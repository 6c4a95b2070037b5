"""Scene objects as PyBullet bodies: prisms extruded from their ``remp-scene/1`` polygons.

A concave footprint becomes several convex prisms (one body: the first piece is the
base, the others are rigidly attached links), never its convex hull: the planner's
geometry and the simulated one are the same.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from shapely.geometry import Polygon

from remp_robot.backends.sim.appearance import cover_texture, hex_rgb, object_seed, top_uv
from remp_robot.geometry.decompose import convex_pieces
from remp_robot.model.scene import ObjectSpec
from remp_robot.model.transform import make_T, quat_xyzw_to_matrix

# Bullet inflates a convex hull by its collision margin.  The collision prisms are shrunk
# by the margin (footprint inwards, top down, bottom up) so that with the margin they are
# the object itself: a prism as given would be 2 mm wider and float 1 mm above the table,
# and neighbours placed a fraction of a millimetre apart (valid by the formats' rules)
# would press on each other.  (A near-zero margin instead makes Bullet's contacts on
# multi-piece bodies unstable: they rest tilted.)
COLLISION_MARGIN_M = 0.001
_PALETTE = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6",
            "#bfef45", "#fabed4", "#469990", "#dcbeff", "#9a6324", "#800000", "#aaffc3", "#000075")


def _prism(vertices2d: np.ndarray, height: float) -> tuple[list[list[float]], list[int]]:
    """Vertices (bottom ring then top ring) and triangle indices of a convex prism."""
    k = len(vertices2d)
    verts = [[float(x), float(y), 0.0] for x, y in vertices2d] + [[float(x), float(y), height] for x, y in vertices2d]
    idx: list[int] = []
    for i in range(1, k - 1):
        idx += [0, i + 1, i]              # bottom, facing down
        idx += [k, k + i, k + i + 1]      # top, facing up
    for i in range(k):
        j = (i + 1) % k
        idx += [i, j, k + j, i, k + j, k + i]
    return verts, idx


def _shrunk_prism(piece: np.ndarray, height: float, margin: float = COLLISION_MARGIN_M) -> list[list[float]]:
    """Vertices of ``piece`` extruded to ``height`` and shrunk by ``margin`` on every face."""
    inner = Polygon(piece).buffer(-margin, join_style="mitre")
    ring = np.asarray(inner.exterior.coords)[:-1] if not inner.is_empty else np.asarray(piece)
    lo, hi = margin, max(height - margin, 2 * margin)
    return [[float(x), float(y), lo] for x, y in ring] + [[float(x), float(y), hi] for x, y in ring]


_BORDER_PX = 2


def _textured_prism(piece: np.ndarray, height: float, lo: np.ndarray, hi: np.ndarray, tex_shape: tuple[int, int]
                    ) -> tuple[list, list[int], list, list]:
    """A convex prism with its own vertices per face (flat normals) and texture
    coordinates: the top face maps onto the cover (the object's bounding box ``[lo, hi]``
    inside a ``_BORDER_PX`` border), sides and bottom onto the border (the base colour)."""
    k = len(piece)
    th, tw = tex_shape
    uv_top = top_uv(piece, lo, hi)
    uv_top = np.stack([(_BORDER_PX + uv_top[:, 0] * (tw - 2 * _BORDER_PX)) / tw,
                       (_BORDER_PX + uv_top[:, 1] * (th - 2 * _BORDER_PX)) / th], axis=1)
    edge_uv = [0.5 / tw, 0.5 / th]
    # the top (facing up) then the bottom (facing down), k vertices each
    verts = [[float(x), float(y), height] for x, y in piece] + [[float(x), float(y), 0.0] for x, y in piece]
    uvs = uv_top.tolist() + [edge_uv] * k
    normals = [[0.0, 0.0, 1.0]] * k + [[0.0, 0.0, -1.0]] * k
    idx = ([v for i in range(1, k - 1) for v in (0, i, i + 1)]
           + [v for i in range(1, k - 1) for v in (k, k + i + 1, k + i)])
    for i in range(k):
        j = (i + 1) % k
        a, b = piece[i], piece[j]
        n = np.array([b[1] - a[1], a[0] - b[0], 0.0])
        n /= max(np.linalg.norm(n), 1e-12)
        s0 = len(verts)
        for (x, y), z in ((a, 0.0), (b, 0.0), (b, height), (a, height)):
            verts.append([float(x), float(y), z])
            uvs.append(edge_uv)
            normals.append(n.tolist())
        idx += [s0, s0 + 1, s0 + 2, s0, s0 + 2, s0 + 3]
    return verts, idx, uvs, normals


def _cover_png(spec: ObjectSpec, index: int, base: str, folder: Path) -> tuple[Path, tuple[int, int], np.ndarray,
                                                                                np.ndarray]:
    """Write the object's cover (with its border) as a PNG; its path, shape and box."""
    import cv2  # noqa: PLC0415

    lo, hi = spec.polygon.min(axis=0), spec.polygon.max(axis=0)
    img = cover_texture((float(hi[0] - lo[0]), float(hi[1] - lo[1])), base, object_seed(spec.id, index))
    full = np.empty((img.shape[0] + 2 * _BORDER_PX, img.shape[1] + 2 * _BORDER_PX, 3), np.uint8)
    full[:] = hex_rgb(base)
    full[_BORDER_PX:-_BORDER_PX, _BORDER_PX:-_BORDER_PX] = img
    path = folder / f"cover-{index}.png"
    cv2.imwrite(str(path), cv2.cvtColor(full, cv2.COLOR_RGB2BGR))
    return path, full.shape[:2], lo, hi


@dataclass(frozen=True)
class SimObject:
    """A body in the sim and what it was made from."""

    spec: ObjectSpec
    body: int
    mass_kg: float
    pieces: int


def create_object(client: int, spec: ObjectSpec, pose: np.ndarray, index: int, mass_kg: float,
                  friction: float, printed: bool = False) -> SimObject:
    """A prism body for ``spec`` standing on the table at SE(2) ``pose`` (world = workspace frame).

    ``printed``: the top carries a procedural book-cover texture
    (:func:`~remp_robot.backends.sim.appearance.cover_texture`) over the object's colour."""
    pieces = convex_pieces(spec.polygon)
    areas = np.array([Polygon(pc).area for pc in pieces])
    base = spec.color or _PALETTE[index % len(_PALETTE)]
    rgba = [*(hex_rgb(base) / 255.0), 1.0]
    col_ids, vis_ids, masses, coms = [], [], [], []
    tex = None
    if printed:
        with tempfile.TemporaryDirectory(prefix="remp-cover-") as tmp:
            png, tex_shape, lo, hi = _cover_png(spec, index, base, Path(tmp))
            tex = p.loadTexture(str(png), physicsClientId=client)
    for pc, area in zip(pieces, areas):
        col_ids.append(p.createCollisionShape(p.GEOM_MESH, vertices=_shrunk_prism(pc, spec.height),
                                              physicsClientId=client))
        if tex is None:
            verts, idx = _prism(pc, spec.height)
            vis_ids.append(p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, rgbaColor=rgba,
                                               physicsClientId=client))
        else:
            verts, idx, uvs, normals = _textured_prism(np.asarray(pc, float), spec.height, lo, hi, tex_shape)
            vis_ids.append(p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, normals=normals,
                                               rgbaColor=[1, 1, 1, 1], physicsClientId=client))
        masses.append(mass_kg * area / areas.sum())
        c = Polygon(pc).centroid
        coms.append([c.x, c.y, spec.height / 2.0])
    yaw = float(pose[2])
    orn = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    n_links = len(pieces) - 1
    body = p.createMultiBody(
        baseMass=masses[0], baseCollisionShapeIndex=col_ids[0], baseVisualShapeIndex=vis_ids[0],
        basePosition=[float(pose[0]), float(pose[1]), 0.0], baseOrientation=orn,
        baseInertialFramePosition=coms[0],
        linkMasses=masses[1:], linkCollisionShapeIndices=col_ids[1:], linkVisualShapeIndices=vis_ids[1:],
        linkPositions=[[0, 0, 0]] * n_links, linkOrientations=[[0, 0, 0, 1]] * n_links,
        linkInertialFramePositions=coms[1:], linkInertialFrameOrientations=[[0, 0, 0, 1]] * n_links,
        linkParentIndices=[0] * n_links, linkJointTypes=[p.JOINT_FIXED] * n_links,
        linkJointAxis=[[0, 0, 1]] * n_links, physicsClientId=client)
    for link in range(-1, n_links):
        if tex is not None:
            p.changeVisualShape(body, link, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
        p.changeDynamics(body, link, lateralFriction=friction, spinningFriction=0.0, rollingFriction=0.0,
                         collisionMargin=COLLISION_MARGIN_M, physicsClientId=client)
    return SimObject(spec, body, mass_kg, len(pieces))


def object_T(client: int, body: int) -> np.ndarray:
    """World pose (4x4) of the object's own frame (its polygon's frame on the table).

    PyBullet reports a base's centre of mass; the object frame is that times the
    inverse of the base's local inertial frame."""
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    inv_pos, inv_orn = p.invertTransform(info[3], info[4])
    pos, orn = p.multiplyTransforms(pos, orn, inv_pos, inv_orn)
    return make_T(quat_xyzw_to_matrix(orn), pos)


def object_pose(client: int, body: int) -> np.ndarray:
    """SE(2) pose ``(x, y, theta)`` of a body's frame, and nothing else (z and tilt dropped)."""
    T = object_T(client, body)
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def object_tilt(client: int, body: int) -> float:
    """Angle between the body's z axis and the vertical (rad): > 0 means it tipped."""
    T = object_T(client, body)
    return math.acos(max(-1.0, min(1.0, T[2, 2])))
