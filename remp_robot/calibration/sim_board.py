"""The calibration board in the sim cell: a textured, visual-only sheet on the table.

The sheet is one quad whose texture coordinates map the board image exactly onto its
place, so the board frame's pose in the workspace (``T_board_in_workspace``) is known to
the simulator.  It has no collision shape (a thin card does not stop the arm) and is
added to the world of a connected :class:`SimCell` without touching the sim modules.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from remp_robot.calibration.board import BoardImage, BoardSpec, board_image

GRID = (8, 6)


@dataclass
class SimBoard:
    body: int
    T_board_in_workspace: np.ndarray
    spec: BoardSpec


def add_board(world, spec: BoardSpec, T_board_in_workspace: np.ndarray, px_per_square: int = 128) -> SimBoard:
    """Put the board into a :class:`SimWorld` (``cell.world`` of a connected cell)."""
    c = world.client
    img: BoardImage = board_image(spec, px_per_square)
    h_px, w_px = img.image.shape
    # The whole image (margin included) as a grid of triangles in board coordinates (z = 0),
    # so that texture interpolation stays local in steep views.
    x0, y0 = img.board_xy_of_pixel_edge(0, 0)
    x1, y1 = img.board_xy_of_pixel_edge(w_px, h_px)
    nx, ny = GRID
    gu, gv = np.meshgrid(np.linspace(0.0, 1.0, nx + 1), np.linspace(0.0, 1.0, ny + 1))
    gu, gv = gu.reshape(-1), gv.reshape(-1)
    pts_board = np.stack([x0 + gu * (x1 - x0), y0 + gv * (y1 - y0), np.zeros_like(gu)], axis=1)
    T = np.asarray(T_board_in_workspace, dtype=float)
    verts = (T[:3, :3] @ pts_board.T).T + T[:3, 3]
    # Texture coordinates: u along image columns; PyBullet reads texture row 0 at v = 1
    # (checked: the other way mirrors the markers and the board is not detected).
    uvs = np.stack([gu, 1.0 - gv], axis=1)
    up = -T[:3, 2]  # the board's z axis points into the table: the printed side faces -z
    # Counter-clockwise seen from the printed side (the grid is an affine image: one winding for all).
    flip = np.cross(verts[1] - verts[0], verts[nx + 2] - verts[0]) @ up < 0
    indices = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            b, c_, d = a + 1, a + nx + 2, a + nx + 1
            indices += [a, c_, b, a, d, c_] if flip else [a, b, c_, a, c_, d]
    vis = p.createVisualShape(p.GEOM_MESH, vertices=verts.tolist(), indices=indices, uvs=uvs.tolist(),
                              normals=[up.tolist()] * len(verts), rgbaColor=[1, 1, 1, 1], physicsClientId=c)
    body = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis,
                             basePosition=[0, 0, 0], physicsClientId=c)
    with tempfile.TemporaryDirectory(prefix="remp-board-") as tmp:
        import cv2

        png = Path(tmp) / "board.png"
        cv2.imwrite(str(png), cv2.cvtColor(img.image, cv2.COLOR_GRAY2BGR))
        tex = p.loadTexture(str(png), physicsClientId=c)
    p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=c)
    return SimBoard(body, T, spec)
