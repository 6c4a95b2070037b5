"""The table plane: RANSAC with open3d on a voxel-downsampled cloud.

The calibrated camera pose already puts the table near z = 0; the fit measures what is
left (a small tilt and height offset) and gives the rigid correction that makes the
fitted plane exactly z = 0.  open3d is required: without it this raises
:class:`MissingDependencyError` (there is no silent fallback).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from remp_robot.config import PerceptionConfig
from remp_robot.perception.errors import BadFrameError, MissingDependencyError

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class TablePlane:
    """The fitted table plane and the correction that maps it to z = 0.

    normal: ``(3,)`` unit normal (pointing up, +z side) in the uncorrected workspace frame.
    offset_m: ``d`` of ``normal . p + d = 0``.
    correction: ``(4, 4)`` rigid transform; applied to points it makes the plane z = 0.
    tilt_rad: angle between ``normal`` and +z.  inliers: RANSAC inliers (voxels).
    """

    normal: np.ndarray
    offset_m: float
    correction: np.ndarray
    tilt_rad: float
    inliers: int


def _open3d():
    try:
        import open3d  # noqa: PLC0415
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            f"the table fit needs open3d ({e}); install it with `pip install open3d-cpu` "
            "(and on Debian `apt-get install libusb-1.0-0`)") from None
    return open3d


def _align_to_z(n: np.ndarray) -> np.ndarray:
    """Rotation (3x3) taking unit vector ``n`` to +z, about the axis ``n x z``."""
    v = np.cross(n, [0.0, 0.0, 1.0])
    s = np.linalg.norm(v)
    return np.eye(3) if s < 1e-12 else Rotation.from_rotvec(v / s * np.arctan2(s, n[2])).as_matrix()


def fit_table(points: np.ndarray, cfg: PerceptionConfig, seed: int = 0) -> TablePlane:
    """Fit the table plane to ``points`` ``(N, 3)`` float (workspace frame, metres).

    Only points within ``table_max_offset_m`` of z = 0 are candidates, so object tops
    cannot win.  The RANSAC plane is refined by least squares on the full-resolution
    inliers.  A plane tilted more than ``table_max_tilt_rad`` or offset more than
    ``table_max_offset_m`` means a bad calibration and raises :class:`BadFrameError`.
    """
    o3d = _open3d()
    near = points[np.abs(points[:, 2]) < cfg.table_max_offset_m]
    if len(near) < 1000:
        raise BadFrameError(f"no table near z = 0 in view ({len(near)} points within "
                            f"{cfg.table_max_offset_m} m); is T_camera_in_workspace right?")
    o3d.utility.random.seed(seed)
    # a regular subsample keeps the voxel grid's cost small (voxels are 5 mm, pixels ~1 mm)
    stride = max(1, len(near) // 60000)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(near[::stride], dtype=np.float64)))
    down = pcd.voxel_down_sample(cfg.table_voxel_m)
    plane, inl = down.segment_plane(distance_threshold=cfg.table_ransac_m, ransac_n=3, num_iterations=300)
    n = np.asarray(plane[:3], dtype=float)
    d = float(plane[3])
    scale = np.linalg.norm(n)
    n, d = n / scale, d / scale
    if n[2] < 0:
        n, d = -n, -d
    # least-squares refinement on the full-resolution points near the RANSAC plane
    sub = near[::max(1, len(near) // 100000)].astype(np.float64)
    sel = sub[np.abs(sub @ n + d) < cfg.table_ransac_m]
    if len(sel) >= 100:
        c = sel.mean(axis=0)
        q = sel - c
        _, vecs = np.linalg.eigh(q.T @ q)  # smallest eigenvector = the plane normal
        n2 = vecs[:, 0] if vecs[2, 0] > 0 else -vecs[:, 0]
        n, d = n2, float(-n2 @ c)
    tilt = float(np.arccos(np.clip(n[2], -1.0, 1.0)))
    if tilt > cfg.table_max_tilt_rad or abs(d) > cfg.table_max_offset_m:
        raise BadFrameError(f"table plane is {np.degrees(tilt):.1f} deg tilted and {abs(d) * 1000:.1f} mm off z = 0: "
                            "beyond the limits for a calibrated camera")
    R = _align_to_z(n)
    pivot = sel.mean(axis=0) if len(sel) else np.zeros(3)
    foot = pivot - (pivot @ n + d) * n  # pivot projected onto the plane
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ foot + np.array([foot[0], foot[1], 0.0])
    log.debug("table: tilt %.3f deg, offset %.2f mm, %d inlier voxels", np.degrees(tilt), d * 1000, len(inl))
    return TablePlane(n, d, T, tilt, len(inl))
