"""Hand-eye calibration of the wrist camera: collect views of the board, solve AX = XB.

Collection (:mod:`remp_robot.calibration.collect`): the arm visits TCP poses
(:mod:`remp_robot.calibration.poses`), and at each one a frame is grabbed with the TCP
pose read at the same moment.  A data folder keeps everything the solve needs, so it
can be rerun offline (``--from-dir``)::

    DIR/handeye.json     format remp-handeye-data/1: board, tcp_length_m, views
    DIR/view-00/ ...     one remp-frame/1 per view (its T_camera_in_workspace is by the
                         config's calibration at collection time, for reference only)

Solve: the board's pose in every frame (ChArUco + PnP), the flange pose in base from the
TCP pose (``T_flange = T_tcp @ inv(tcp_in_flange)``), then ``cv2.calibrateHandEye`` with
every method; the one with the smallest AX = XB residual is kept.

Residual (the definition used throughout): for every pair of views ``i < j`` the flange
motion ``A = inv(F_i) F_j`` and the camera motion ``B = C_i inv(C_j)`` (``C`` = board in
camera) should satisfy ``A X = X B``; the translation and the rotation angle of
``inv(A X) X B`` are the pair's inconsistency, and the residual is their mean over all
pairs (metres, radians).  Zero means every view agrees on the same camera mounting.
"""
from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from remp_robot.calibration.board import BoardDetector, BoardPose, BoardSpec
from remp_robot.errors import InputError
from remp_robot.model.frame import Frame, FrameFormatError, read_frame, write_frame
from remp_robot.model.files import atomic_write, ensure_dir
from remp_robot.model.io import read_json
from remp_robot.model.transform import T_to_pose6, invert, make_T, pose6_to_T, rotation_angle_between

log = logging.getLogger(__name__)

DATA_FORMAT = "remp-handeye-data/1"
DATA_FILE = "handeye.json"
METHODS = ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS")
MIN_VIEWS = 3


class CalibrationFailed(RuntimeError):
    """The data were read but do not give a calibration (too few usable views, ...)."""


@dataclass
class View:
    """One calibration view: the TCP pose (base frame, UR 6-vector) and the frame."""

    tcp_pose_in_base: np.ndarray
    frame: Frame
    name: str = ""


@dataclass
class HandEyeData:
    board: BoardSpec
    tcp_length_m: float
    views: list[View]
    backend: str = "sim"
    sim_truth: dict | None = None  # the simulator's truth, for evaluation only (never solved from)


# --- the data folder ------------------------------------------------------------------------
def save_data(data: HandEyeData, folder: str | Path) -> Path:
    folder = ensure_dir(folder)
    entries = []
    for i, v in enumerate(data.views):
        name = v.name or f"view-{i:02d}"
        write_frame(v.frame, folder / name)
        entries.append({"frame": name, "tcp_pose_in_base": [float(x) for x in v.tcp_pose_in_base]})
    doc = {"format": DATA_FORMAT, "backend": data.backend, "board": data.board.to_dict(),
           "tcp_length_m": data.tcp_length_m, "views": entries}
    if data.sim_truth is not None:
        doc["sim_truth"] = data.sim_truth
    atomic_write(folder / DATA_FILE, json.dumps(doc, indent=1))
    return folder


def load_data(folder: str | Path) -> HandEyeData:
    """Read a data folder written by :func:`save_data`; a broken one raises InputError."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such calibration data folder")
    meta = folder / DATA_FILE
    if not meta.is_file():
        raise InputError(f"{folder}: not a calibration data folder (no {DATA_FILE})")
    doc = read_json(meta, InputError)
    if not isinstance(doc, dict) or doc.get("format") != DATA_FORMAT:
        raise InputError(f"{meta}: format must be {DATA_FORMAT!r}")
    board = BoardSpec.from_dict(doc.get("board") or {})
    tcp_len = doc.get("tcp_length_m")
    if isinstance(tcp_len, bool) or not isinstance(tcp_len, (int, float)) or not tcp_len > 0:
        raise InputError(f"{meta}: 'tcp_length_m' must be a positive number")
    entries = doc.get("views")
    if not isinstance(entries, list):
        raise InputError(f"{meta}: 'views' must be a list")
    views = []
    for k, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("frame"), str):
            raise InputError(f"{meta}: views[{k}] needs a 'frame' folder name")
        try:
            pose = np.array(e.get("tcp_pose_in_base"), dtype=float)
        except (TypeError, ValueError):
            pose = np.zeros(0)
        if pose.shape != (6,) or not np.all(np.isfinite(pose)):
            raise InputError(f"{meta}: views[{k}].tcp_pose_in_base must be 6 finite numbers")
        name = e["frame"]
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise InputError(f"{meta}: views[{k}].frame must be a folder inside {folder}")
        try:
            frame = read_frame(folder / name)
        except FrameFormatError as err:
            raise InputError(str(err)) from None
        views.append(View(pose, frame, name))
    truth = doc.get("sim_truth")
    return HandEyeData(board, float(tcp_len), views, str(doc.get("backend", "")),
                       truth if isinstance(truth, dict) else None)


# --- solve --------------------------------------------------------------------------------
def flange_in_base(tcp_pose_in_base, tcp_length_m: float) -> np.ndarray:
    return pose6_to_T(tcp_pose_in_base) @ invert(make_T(None, [0.0, 0.0, tcp_length_m]))


def ax_xb_residual(T_flange_in_base: Sequence[np.ndarray], T_board_in_camera: Sequence[np.ndarray],
                   X: np.ndarray) -> tuple[float, float]:
    """Mean translation (m) and rotation (rad) inconsistency of ``A X = X B`` over all pairs."""
    errs_t, errs_r = [], []
    n = len(T_flange_in_base)
    for i in range(n):
        for j in range(i + 1, n):
            A = invert(T_flange_in_base[i]) @ T_flange_in_base[j]
            B = T_board_in_camera[i] @ invert(T_board_in_camera[j])
            E = invert(A @ X) @ (X @ B)
            errs_t.append(float(np.linalg.norm(E[:3, 3])))
            errs_r.append(rotation_angle_between(np.eye(3), E[:3, :3]))
    if not errs_t:
        return math.nan, math.nan
    return float(np.mean(errs_t)), float(np.mean(errs_r))


@dataclass
class MethodResult:
    method: str
    T_camera_in_flange: np.ndarray | None
    residual_m: float = math.nan
    residual_rad: float = math.nan
    error: str = ""

    def to_json(self) -> dict:
        d = {"residual_m": self.residual_m, "residual_rad": self.residual_rad}
        if self.T_camera_in_flange is not None:
            d["camera_in_flange"] = [float(v) for v in T_to_pose6(self.T_camera_in_flange)]
        if self.error:
            d["error"] = self.error
        return d


@dataclass
class HandEyeResult:
    best: MethodResult
    methods: dict[str, MethodResult]
    views_used: list[str]
    views_rejected: dict[str, str]
    reprojection_px: float = math.nan

    @property
    def camera_in_flange(self) -> list[float]:
        return [float(v) for v in T_to_pose6(self.best.T_camera_in_flange)]


def detect_views(data: HandEyeData) -> tuple[list[tuple[View, BoardPose]], dict[str, str]]:
    det = BoardDetector(data.board)
    good, rejected = [], {}
    for v in data.views:
        bp = det.detect(v.frame)
        if bp.ok:
            good.append((v, bp))
        else:
            rejected[v.name] = bp.reason
    return good, rejected


def solve(data: HandEyeData, methods: Sequence[str] = METHODS) -> HandEyeResult:
    """Solve with every method, keep the one with the smallest AX = XB translation
    residual (rotation residual breaks ties).  Raises :class:`CalibrationFailed`."""
    import cv2

    good, rejected = detect_views(data)
    for name, why in rejected.items():
        log.info("%s: board not used: %s", name, why)
    if len(good) < MIN_VIEWS:
        example = f"; e.g. {next(iter(rejected.values()))}" if rejected else ""
        raise CalibrationFailed(f"{len(good)} views show the board ({len(data.views)} given, "
                                f"{MIN_VIEWS} needed){example}")
    F = [flange_in_base(v.tcp_pose_in_base, data.tcp_length_m) for v, _ in good]
    C = [bp.T_board_in_camera for _, bp in good]
    R_g2b = [T[:3, :3] for T in F]
    t_g2b = [T[:3, 3].reshape(3, 1) for T in F]
    R_t2c = [T[:3, :3] for T in C]
    t_t2c = [T[:3, 3].reshape(3, 1) for T in C]
    results: dict[str, MethodResult] = {}
    for m in methods:
        flag = getattr(cv2, f"CALIB_HAND_EYE_{m}")
        try:
            R, t = cv2.calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, method=flag)
        except cv2.error as e:
            results[m] = MethodResult(m, None, error=str(e).strip().splitlines()[-1])
            continue
        R = np.asarray(R, dtype=float)
        t = np.asarray(t, dtype=float).reshape(3)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            results[m] = MethodResult(m, None, error="no finite solution")
            continue
        X = make_T(Rotation.from_matrix(R).as_matrix(), t)  # orthonormal (some methods' R is not quite)
        rt, rr = ax_xb_residual(F, C, X)
        results[m] = MethodResult(m, X, rt, rr)
    ok = [r for r in results.values() if r.T_camera_in_flange is not None]
    if not ok:
        raise CalibrationFailed("no hand-eye method gave a solution: " +
                                "; ".join(f"{r.method}: {r.error}" for r in results.values()))
    best = min(ok, key=lambda r: (r.residual_m, r.residual_rad))
    reproj = float(np.mean([bp.reprojection_px for _, bp in good]))
    return HandEyeResult(best, results, [v.name for v, _ in good], rejected, reproj)


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (rad) between two poses."""
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])), rotation_angle_between(T_a[:3, :3], T_b[:3, :3])


# --- the result file ------------------------------------------------------------------------
def fragment_yaml(section: str, key: str, values: Sequence[float], comments: Sequence[str],
                  provenance: dict | None = None) -> str:
    """A config fragment ``{section: {key: [...]}}`` with ``#`` comment lines above it
    (``load_config`` reads it; comments carry what the config has no key for) and, when
    given, a ``provenance`` block: the kind, date and quality figures the loader keeps
    aside (``remp-robot config show`` and ``run`` print them)."""
    import yaml

    lines = [f"# {c}" if c else "#" for c in comments]
    nums = ", ".join(f"{float(v):.6f}" for v in values)
    lines += [f"{section}:", f"  {key}: [{nums}]", ""]
    text = "\n".join(lines)
    if provenance:
        text += yaml.safe_dump({"provenance": provenance}, sort_keys=False, width=1000)
    return text


def now_utc() -> str:
    """The date a calibration is stamped with (UTC, to the second)."""
    from datetime import datetime, timezone

    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def hand_eye_yaml(result: HandEyeResult, source: str, notes: Sequence[str] = ()) -> str:
    b = result.best
    comments = [
        "Hand-eye calibration: the camera's optical frame in the flange frame, [x y z rx ry rz] (m, rad).",
        f"Made by `remp-robot calibrate hand-eye` ({source}).",
        "Paste into a config, or pass this file with --config (a valid config fragment).",
        f"method {b.method}: AX = XB residual {b.residual_m * 1e3:.3f} mm / {math.degrees(b.residual_rad):.4f} deg "
        f"(mean over all pairs of {len(result.views_used)} views); board reprojection "
        f"{result.reprojection_px:.3f} px",
        "all methods (residual mm / deg):",
    ]
    for m, r in result.methods.items():
        if r.T_camera_in_flange is None:
            comments.append(f"  {m}: failed: {r.error}")
        else:
            comments.append(f"  {m}: {r.residual_m * 1e3:.3f} / {math.degrees(r.residual_rad):.4f}")
    if result.views_rejected:
        comments.append(f"views without the board: {', '.join(sorted(result.views_rejected))}")
    comments += list(notes)
    prov = {"kind": "hand-eye", "date": now_utc(), "source": source,
            "quality": f"AX = XB residual {b.residual_m * 1e3:.3f} mm / {math.degrees(b.residual_rad):.4f} deg, "
                       f"board reprojection {result.reprojection_px:.3f} px, {len(result.views_used)} views",
            "figures": {"residual_m": round(b.residual_m, 9), "residual_rad": round(b.residual_rad, 9),
                        "reprojection_px": round(result.reprojection_px, 4), "views": len(result.views_used),
                        "method": b.method}}
    return fragment_yaml("cell", "camera_in_flange", result.camera_in_flange, comments, prov)
