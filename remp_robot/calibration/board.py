"""The ChArUco calibration board: its layout, its printable image, and its pose in a frame.

Board frame (OpenCV's): origin at the outer corner of the top-left square of the printed
pattern, x along the image columns, y along the image rows, z into the board (so a board
lying face up on the table has z pointing down).  Chessboard corner ``i`` is at
``board.getChessboardCorners()[i]`` in that frame.

Needs OpenCV >= 4.7 (``cv2.aruco.CharucoBoard`` / ``CharucoDetector``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from remp_robot.errors import InputError
from remp_robot.model.files import atomic_write
from remp_robot.model.frame import Frame
from remp_robot.model.transform import make_T, rot_z, rotvec_to_matrix

MIN_CORNERS = 6


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: ``squares`` (columns, rows), square and marker side (m), the
    ArUco dictionary (a ``cv2.aruco.DICT_*`` name) and the white margin of its image."""

    squares: tuple[int, int] = (7, 5)
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"
    margin_squares: float = 0.5

    def __post_init__(self):
        import cv2

        sx, sy = self.squares
        if sx < 3 or sy < 3:
            raise InputError(f"board: at least 3 x 3 squares, got {sx} x {sy}")
        if not (0 < self.marker_m < self.square_m):
            raise InputError(f"board: the marker ({self.marker_m} m) must be smaller than the square "
                             f"({self.square_m} m)")
        if not hasattr(cv2.aruco, self.dictionary):
            raise InputError(f"board: unknown ArUco dictionary {self.dictionary!r}")
        if self.margin_squares < 0:
            raise InputError("board: margin_squares must be >= 0")

    @property
    def size_m(self) -> tuple[float, float]:
        """Width and height of the chessboard area (without the margin)."""
        return self.squares[0] * self.square_m, self.squares[1] * self.square_m

    def to_dict(self) -> dict:
        return {**asdict(self), "squares": list(self.squares)}

    @classmethod
    def from_dict(cls, d: dict) -> "BoardSpec":
        try:
            return cls(squares=tuple(int(v) for v in d["squares"]), square_m=float(d["square_m"]),
                       marker_m=float(d["marker_m"]), dictionary=str(d["dictionary"]),
                       margin_squares=float(d.get("margin_squares", 0.5)))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"board: bad description {d!r}: {e}") from None

    def cv_board(self):
        import cv2

        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(tuple(self.squares), self.square_m, self.marker_m, dictionary)


@dataclass(frozen=True)
class BoardImage:
    """The board's printable image (grey, uint8) and where its board frame lies in it:
    board point ``(x, y)`` (m) is at pixel edge coordinate ``origin_px + (x, y) * px_per_m``."""

    image: np.ndarray
    px_per_m: float
    origin_px: float

    @property
    def size_m(self) -> tuple[float, float]:
        h, w = self.image.shape
        return w / self.px_per_m, h / self.px_per_m

    def board_xy_of_pixel_edge(self, u: float, v: float) -> tuple[float, float]:
        return (u - self.origin_px) / self.px_per_m, (v - self.origin_px) / self.px_per_m


def board_image(spec: BoardSpec, px_per_square: int = 128) -> BoardImage:
    """Render the board with its white margin (for printing, or as the sim's texture)."""
    margin = int(round(spec.margin_squares * px_per_square))
    sx, sy = spec.squares
    size = (sx * px_per_square + 2 * margin, sy * px_per_square + 2 * margin)
    img = spec.cv_board().generateImage(size, marginSize=margin, borderBits=1)
    return BoardImage(img, px_per_square / spec.square_m, float(margin))


def write_board_png(spec: BoardSpec, path: str | Path, px_per_square: int = 128) -> Path:
    """The board's image as a PNG, written atomically (an unwritable path: ``OutputError``)."""
    import cv2

    return atomic_write(path, cv2.imencode(".png", board_image(spec, px_per_square).image)[1].tobytes())


@dataclass(frozen=True)
class BoardPose:
    """The board seen in one frame: ``T_board_in_camera`` (None when not found, with
    ``reason``), the corners used and the RMS reprojection error (px)."""

    T_board_in_camera: np.ndarray | None
    n_corners: int
    reprojection_px: float = math.nan
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.T_board_in_camera is not None


class BoardDetector:
    """Detects one board in colour frames and estimates its pose (no lens distortion)."""

    def __init__(self, spec: BoardSpec, min_corners: int = MIN_CORNERS):
        import cv2

        self.spec = spec
        self.board = spec.cv_board()
        self.detector = cv2.aruco.CharucoDetector(self.board)
        self.min_corners = max(4, min_corners)

    def detect(self, frame: Frame) -> BoardPose:
        import cv2

        gray = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
        corners, ids, _, marker_ids = self.detector.detectBoard(gray)
        n = 0 if ids is None else len(ids)
        if n < self.min_corners:
            n_markers = 0 if marker_ids is None else len(marker_ids)
            return BoardPose(None, n, reason=f"{n} ChArUco corners found ({n_markers} markers), "
                                             f"{self.min_corners} needed")
        obj, img = self.board.matchImagePoints(corners, ids)
        obj = obj.reshape(-1, 3).astype(np.float64)
        img = img.reshape(-1, 2).astype(np.float64)
        if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(axis=0), tol=1e-6) < 2:
            return BoardPose(None, n, reason=f"the {n} corners found lie on one line")
        K = frame.intrinsics.matrix()
        dist = np.zeros(5)
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            return BoardPose(None, n, reason="solvePnP failed")
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            return BoardPose(None, n, reason="solvePnP gave no finite pose")
        proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
        T = make_T(rotvec_to_matrix(rvec.reshape(3)), tvec.reshape(3))
        if T[2, 3] <= 0:
            return BoardPose(None, n, rms, reason="the board pose found lies behind the camera")
        return BoardPose(T, n, rms)


# --- where a board lies on the table (pure geometry; the sim puts one there too) ---------
BOARD_THICKNESS_M = 0.002
def board_on_table(x: float, y: float, yaw: float, thickness_m: float = BOARD_THICKNESS_M) -> np.ndarray:
    """``T_board_in_workspace`` of a board lying face up with its board-frame origin at
    ``(x, y)`` on the table and its x axis at ``yaw``; its z axis points into the table."""
    R = rot_z(yaw) @ np.diag([1.0, -1.0, -1.0])
    return make_T(R, [x, y, thickness_m])


def centred_board_pose(spec: BoardSpec, cx: float, cy: float, yaw: float = 0.0,
                       thickness_m: float = BOARD_THICKNESS_M) -> np.ndarray:
    """``T_board_in_workspace`` of a face-up board whose pattern is centred on ``(cx, cy)``."""
    w, h = spec.size_m
    T = board_on_table(0.0, 0.0, yaw, thickness_m)
    centre_in_board = np.array([w / 2, h / 2, 0.0])
    T[:3, 3] = np.array([cx, cy, thickness_m]) - T[:3, :3] @ centre_in_board
    return T


def default_board_pose(spec: BoardSpec, workspace) -> np.ndarray:
    """Where the sim puts the board: centred on the table, turned by 0 rad."""
    return centred_board_pose(spec, workspace.width / 2, workspace.depth / 2, 0.0)
