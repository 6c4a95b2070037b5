"""A calibration you can see: the table outline, the fence box and the workspace axes
drawn into a live camera frame through the cell's calibration, and the board's corners
where the calibration puts them against where the camera finds them.

With the calibration right, the drawn table edges lie on the table's edges in the image.
A ChArUco board lying on the table gives numbers: its corners are found in the image
and its pose solved from them alone (PnP); the calibration says the board lies on the
table (at ``--board-at`` when given, else where it was found, pressed onto the table
plane); those expected corners, projected through the calibration, miss the corners
found by ``reprojection_px`` (RMS) and lie ``error_mm`` (RMS) from the corners measured.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from remp_robot.calibration.board import BOARD_THICKNESS_M, BoardDetector, BoardSpec
from remp_robot.model.frame import Frame
from remp_robot.model.transform import invert

AXIS_M = 0.10
COLOURS = {"table": (255, 210, 0), "fence": (255, 64, 255), "x": (255, 40, 40), "y": (40, 220, 40),
           "z": (60, 120, 255), "found": (0, 255, 0), "expected": (255, 0, 0), "text": (255, 255, 255)}


@dataclass
class CheckResult:
    """The drawn image (RGB) and the board's figures (None when no board was seen)."""

    image: np.ndarray
    reprojection_px: float | None = None
    error_mm: float | None = None
    n_corners: int = 0
    board: str = ""                      # what was seen of the board, in words
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"reprojection_px": self.reprojection_px, "error_mm": self.error_mm, "board_corners": self.n_corners,
                "board": self.board}


def project(frame: Frame, pts_ws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of workspace points through the frame's pose, and which lie in front."""
    T = invert(frame.T_camera_in_workspace)
    p = np.asarray(pts_ws, float) @ T[:3, :3].T + T[:3, 3]
    front = p[:, 2] > 1e-3
    K = frame.intrinsics.matrix()
    uv = (p @ K.T)[:, :2] / np.where(front, p[:, 2], 1.0)[:, None]
    return uv, front


def _segments(img, frame: Frame, pairs, colour, width: int = 2) -> None:
    import cv2

    h, w = img.shape[:2]
    for a, b in pairs:
        uv, front = project(frame, np.array([a, b], float))
        if not front.all():
            continue
        ok, p1, p2 = cv2.clipLine((0, 0, w, h), tuple(int(round(v)) for v in uv[0]),
                                  tuple(int(round(v)) for v in uv[1]))
        if ok:
            cv2.line(img, p1, p2, colour, width, cv2.LINE_AA)


def _label(img, frame: Frame, pt, text: str, colour) -> None:
    import cv2

    uv, front = project(frame, np.array([pt], float))
    if front[0]:
        cv2.putText(img, text, (int(uv[0, 0]) + 4, int(uv[0, 1]) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6, colour, 2,
                    cv2.LINE_AA)


def _box_edges(lo, hi, T_box_in_ws) -> list[tuple[np.ndarray, np.ndarray]]:
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    corners = corners @ T_box_in_ws[:3, :3].T + T_box_in_ws[:3, 3]
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if bin(i ^ j).count("1") == 1:
                edges.append((corners[i], corners[j]))
    return edges


def draw_cell(frame: Frame, width_m: float, depth_m: float, fence=None,
              T_workspace_in_base: np.ndarray | None = None) -> np.ndarray:
    """The frame's colour image with the table outline, the fence box (``fence``: the
    cell's :class:`~remp_robot.backends.safety.Fence`) and the workspace axes drawn in."""
    img = np.ascontiguousarray(frame.color.copy())
    if fence is not None and T_workspace_in_base is not None:
        T_box_in_ws = invert(T_workspace_in_base) @ fence.T_box_in_base
        _segments(img, frame, _box_edges(fence.lo, fence.hi, T_box_in_ws), COLOURS["fence"], 1)
    c = [np.array(p, float) for p in ((0, 0, 0), (width_m, 0, 0), (width_m, depth_m, 0), (0, depth_m, 0))]
    _segments(img, frame, [(c[i], c[(i + 1) % 4]) for i in range(4)], COLOURS["table"], 3)
    o = np.zeros(3)
    for axis, name in enumerate("xyz"):
        tip = o.copy()
        tip[axis] = AXIS_M
        _segments(img, frame, [(o, tip)], COLOURS[name], 3)
        _label(img, frame, tip, name, COLOURS[name])
    return img


def board_check(frame: Frame, img: np.ndarray, spec: BoardSpec, T_board_in_workspace: np.ndarray | None = None,
                thickness_m: float = BOARD_THICKNESS_M) -> tuple[float | None, float | None, int, str]:
    """Find the board, draw its corners found (green circles) and expected by the
    calibration (red crosses) into ``img``; returns (RMS px, RMS mm, corners, words)."""
    import cv2

    detector = BoardDetector(spec)
    pose = detector.detect(frame)
    if not pose.ok:
        return None, None, pose.n_corners, f"no board seen ({pose.reason})"
    gray = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = detector.detector.detectBoard(gray)
    obj, found = detector.board.matchImagePoints(corners, ids)
    obj, found = obj.reshape(-1, 3).astype(float), found.reshape(-1, 2).astype(float)
    T_cam = frame.T_camera_in_workspace
    measured = obj @ (T_cam @ pose.T_board_in_camera)[:3, :3].T + (T_cam @ pose.T_board_in_camera)[:3, 3]
    if T_board_in_workspace is not None:
        expected = obj @ T_board_in_workspace[:3, :3].T + T_board_in_workspace[:3, 3]
        where = "at --board-at"
    else:  # where it was found, on the table plane: the calibration's table height and tilt
        expected = measured.copy()
        expected[:, 2] = thickness_m
        where = "on the table plane"
    uv, front = project(frame, expected)
    err_px = float(np.sqrt(np.mean(np.sum((uv[front] - found[front]) ** 2, axis=1)))) if front.any() else math.nan
    err_mm = float(np.sqrt(np.mean(np.sum((expected - measured) ** 2, axis=1)))) * 1e3
    for (u, v), (eu, ev) in zip(found, uv):
        cv2.circle(img, (int(round(u)), int(round(v))), 5, COLOURS["found"], 2, cv2.LINE_AA)
        cv2.drawMarker(img, (int(round(eu)), int(round(ev))), COLOURS["expected"], cv2.MARKER_CROSS, 10, 2)
    return err_px, err_mm, len(found), f"board {where}: {len(found)} corners"


def check_frame(frame: Frame, width_m: float, depth_m: float, fence=None, T_workspace_in_base=None,
                spec: BoardSpec | None = BoardSpec(), T_board_in_workspace=None) -> CheckResult:
    """The picture and the figures of one frame (see the module's doc)."""
    import cv2

    img = draw_cell(frame, width_m, depth_m, fence, T_workspace_in_base)
    res = CheckResult(img)
    if spec is not None:
        res.reprojection_px, res.error_mm, res.n_corners, res.board = board_check(frame, img, spec,
                                                                                 T_board_in_workspace)
    lines = ["yellow: table   magenta: fence   x red, y green, z blue (0.1 m)"]
    if res.reprojection_px is not None:
        lines.append(f"{res.board}: expected (red +) vs found (green o): {res.reprojection_px:.2f} px, "
                     f"{res.error_mm:.1f} mm RMS")
    elif res.board:
        lines.append(res.board)
    for i, text in enumerate(lines):
        y = 28 + 26 * i
        cv2.putText(img, text, (12, y), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(img, text, (12, y), cv2.FONT_HERSHEY_SIMPLEX, 0.7, COLOURS["text"], 1, cv2.LINE_AA)
    return res


def write_png(img: np.ndarray, path) -> None:
    import cv2

    from remp_robot.model.files import atomic_write

    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    atomic_write(path, buf.tobytes())
