"""One RGB-D camera frame (``remp-frame/1``): colour, aligned depth, intrinsics, camera pose.

Reading and writing the folder format needs OpenCV (PNG codecs); it is imported only
there, so the model stays importable without it.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from remp_robot.errors import InputError
from remp_robot.model.files import OutputError, atomic_write, ensure_dir
from remp_robot.model.io import read_json
from remp_robot.model.jsonable import jsonable

FRAME_FORMAT = "remp-frame/1"


class FrameFormatError(InputError):
    """A ``remp-frame/1`` folder cannot be read."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels), no distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Frame:
    """A grab: colour ``(H, W, 3)`` uint8 RGB, depth ``(H, W)`` uint16 in units of
    ``depth_scale_m`` (0 = no reading), along the camera z axis (OpenCV frame).

    ``T_camera_in_workspace`` is filled in by whoever knows the camera's pose (the
    robot's TCP pose times the hand-eye calibration, and the table calibration); a bare
    camera grab leaves it ``None``.
    """

    color: np.ndarray
    depth_raw: np.ndarray
    depth_scale_m: float
    intrinsics: Intrinsics
    timestamp: float
    camera: str
    T_camera_in_workspace: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def depth_m(self) -> np.ndarray:
        """Depth in metres, NaN where there is no reading."""
        d = self.depth_raw.astype(np.float32) * np.float32(self.depth_scale_m)
        d[self.depth_raw == 0] = np.nan
        return d

    def with_pose(self, T_camera_in_workspace: np.ndarray, **extra: Any) -> "Frame":
        return replace(self, T_camera_in_workspace=np.asarray(T_camera_in_workspace, dtype=float),
                       extra={**self.extra, **extra})


def write_frame(frame: Frame, folder: str | Path) -> Path:
    """Write ``frame.json``, ``color.png`` and ``depth.png`` into ``folder`` (created)."""
    import cv2

    if frame.T_camera_in_workspace is None:
        raise ValueError("a remp-frame/1 needs T_camera_in_workspace")
    folder = ensure_dir(folder)  # a folder that cannot be made or written: OutputError
    if not cv2.imwrite(str(folder / "color.png"), cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR)):
        raise OutputError(f"{folder / 'color.png'}: cannot write")
    if not cv2.imwrite(str(folder / "depth.png"), frame.depth_raw.astype(np.uint16)):
        raise OutputError(f"{folder / 'depth.png'}: cannot write")
    k = frame.intrinsics
    doc = {
        "format": FRAME_FORMAT,
        "width": k.width, "height": k.height,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "depth_scale_m": frame.depth_scale_m,
        "T_camera_in_workspace": jsonable(frame.T_camera_in_workspace),
        "timestamp": frame.timestamp,
        "camera": frame.camera,
        **jsonable(frame.extra),
    }
    atomic_write(folder / "frame.json", json.dumps(doc, indent=1))
    return folder


def _num(doc: dict, key: str, where: str, positive: bool = False) -> float:
    v = doc.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise FrameFormatError(f"{where}: {key!r} must be a {'positive ' if positive else ''}finite number, got {v!r}")
    return float(v)


def read_frame(folder: str | Path) -> Frame:
    """Read a ``remp-frame/1`` folder; a broken one raises :class:`FrameFormatError`."""
    import cv2

    folder = Path(folder)
    meta = folder / "frame.json"
    if not meta.is_file():
        raise FrameFormatError(f"{folder}: not a remp-frame/1 folder (no frame.json)")
    doc = read_json(meta, FrameFormatError)
    if not isinstance(doc, dict) or doc.get("format") != FRAME_FORMAT:
        raise FrameFormatError(f"{meta}: format must be {FRAME_FORMAT!r}")
    w, h = doc.get("width"), doc.get("height")
    if not (isinstance(w, int) and isinstance(h, int) and w > 0 and h > 0):
        raise FrameFormatError(f"{meta}: width and height must be positive integers")
    intr = doc.get("intrinsics")
    if not isinstance(intr, dict):
        raise FrameFormatError(f"{meta}: 'intrinsics' must be an object with fx, fy, cx, cy")
    k = Intrinsics(w, h, _num(intr, "fx", str(meta), True), _num(intr, "fy", str(meta), True),
                   _num(intr, "cx", str(meta)), _num(intr, "cy", str(meta)))
    scale = _num(doc, "depth_scale_m", str(meta), True)
    try:
        T = np.array(doc.get("T_camera_in_workspace"), dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise FrameFormatError(f"{meta}: 'T_camera_in_workspace' must be a 4x4 rigid transform")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise FrameFormatError(f"{meta}: 'T_camera_in_workspace' has no proper rotation")
    color = cv2.imread(str(folder / "color.png"), cv2.IMREAD_COLOR)
    depth = cv2.imread(str(folder / "depth.png"), cv2.IMREAD_UNCHANGED)
    if color is None:
        raise FrameFormatError(f"{folder / 'color.png'}: missing or not an image")
    if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
        raise FrameFormatError(f"{folder / 'depth.png'}: missing or not a 16-bit single-channel image")
    if color.shape[:2] != (h, w) or depth.shape != (h, w):
        raise FrameFormatError(f"{folder}: images are not {w}x{h} as frame.json says")
    known = {"format", "width", "height", "intrinsics", "depth_scale_m", "T_camera_in_workspace", "timestamp", "camera"}
    ts = doc.get("timestamp", 0.0)
    return Frame(
        color=cv2.cvtColor(color, cv2.COLOR_BGR2RGB), depth_raw=depth, depth_scale_m=scale, intrinsics=k,
        timestamp=float(ts) if isinstance(ts, (int, float)) else 0.0, camera=str(doc.get("camera", "")),
        T_camera_in_workspace=T, extra={k2: v for k2, v in doc.items() if k2 not in known},
    )
