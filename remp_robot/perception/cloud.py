"""Back-projection of a ``remp-frame/1`` frame to a coloured point cloud in the workspace.

Pinhole model without distortion, OpenCV camera axes (x right, y down, z forward);
``T_camera_in_workspace`` maps camera to workspace coordinates.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from remp_robot.model.frame import Frame
from remp_robot.perception.errors import BadFrameError

log = logging.getLogger(__name__)

MIN_VALID_FRACTION = 0.05


@dataclass(frozen=True, eq=False)
class Cloud:
    """Points seen in one frame.

    points: ``(N, 3)`` float32, workspace frame, metres.
    colors: ``(N, 3)`` uint8 RGB of the same pixels.
    pixels: ``(N, 2)`` int32 ``(row, col)`` of each point in the frame's image.
    """

    points: np.ndarray
    colors: np.ndarray
    pixels: np.ndarray

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def transformed(self, T: np.ndarray) -> "Cloud":
        """The same cloud with ``T`` (4x4) applied to its points."""
        p = self.points
        return Cloud(rigid(T, p[:, 0], p[:, 1], p[:, 2]), self.colors, self.pixels)


def rigid(T: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``(N, 3)`` float32: ``T`` (4x4) applied to the points ``(x, y, z)``, column by column
    (no BLAS call: its threads only contend on a busy machine for a 3x3 product)."""
    T = np.asarray(T, dtype=np.float32)
    out = np.empty((len(x), 3), np.float32)
    for r in range(3):
        out[:, r] = x * T[r, 0] + y * T[r, 1] + z * T[r, 2] + T[r, 3]
    return out


def check_frame(frame: Frame) -> None:
    """Raise :class:`BadFrameError` for a frame that perception cannot use."""
    k = frame.intrinsics
    if frame.T_camera_in_workspace is None:
        raise BadFrameError(f"frame from {frame.camera or 'a camera'!r} has no T_camera_in_workspace (camera pose)")
    T = np.asarray(frame.T_camera_in_workspace, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise BadFrameError("T_camera_in_workspace must be a finite 4x4 transform")
    if frame.depth_raw.shape != (k.height, k.width) or frame.color.shape[:2] != (k.height, k.width):
        raise BadFrameError(f"colour {frame.color.shape[:2]} and depth {frame.depth_raw.shape} images are not "
                            f"{k.width}x{k.height} as the intrinsics say")
    if frame.color.ndim != 3 or frame.color.shape[2] != 3 or frame.color.dtype != np.uint8:
        raise BadFrameError("colour image must be (H, W, 3) uint8 RGB")
    frac = float(np.count_nonzero(frame.depth_raw)) / frame.depth_raw.size
    if frac < MIN_VALID_FRACTION:
        raise BadFrameError(f"only {100 * frac:.1f} % of the depth image has readings "
                            f"(need {100 * MIN_VALID_FRACTION:.0f} %)")


def frame_cloud(frame: Frame) -> Cloud:
    """Every pixel with a depth reading, back-projected into the workspace (vectorised).

    ``p_cam = z * ((u - cx) / fx, (v - cy) / fy, 1)`` for pixel column u, row v and depth z
    (metres along the camera z axis); ``p_ws = R p_cam + t`` with ``T_camera_in_workspace``.
    """
    check_frame(frame)
    k = frame.intrinsics
    rows, cols = np.nonzero(frame.depth_raw)
    z = frame.depth_raw[rows, cols].astype(np.float32) * np.float32(frame.depth_scale_m)
    x = (cols.astype(np.float32) - np.float32(k.cx)) * (z / np.float32(k.fx))
    y = (rows.astype(np.float32) - np.float32(k.cy)) * (z / np.float32(k.fy))
    pts = rigid(frame.T_camera_in_workspace, x, y, z)
    log.debug("cloud: %d points from %dx%d frame", len(z), k.width, k.height)
    return Cloud(pts, frame.color[rows, cols], np.stack([rows, cols], axis=1).astype(np.int32))
