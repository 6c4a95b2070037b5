"""The simulated wrist D455: a pinhole render from the camera link, with depth noise.

Colour and depth come from one PyBullet render (TinyRenderer, or EGL where available)
through a projection matrix built from the configured intrinsics.  Depth noise follows
the stereo model of a RealSense: axial error grows with the square of the distance,
``sigma_z = z^2 * sigma_disparity / (f * baseline)``; pixels on depth edges drop out
(read 0) with a probability; readings are quantised to ``depth_scale_m``.  The light is
``sim.lighting`` (:data:`~remp_robot.backends.sim.appearance.LIGHTING`); what the objects
look like is ``sim.appearance`` (:mod:`~remp_robot.backends.sim.appearance`).
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from remp_robot.backends.interfaces import Camera
from remp_robot.backends.sim.appearance import LIGHTING
from remp_robot.backends.sim.world import SimWorld
from remp_robot.config import CameraConfig, SimConfig
from remp_robot.model.frame import Frame, Intrinsics


def projection_matrix(k: Intrinsics, near: float, far: float) -> list[float]:
    """OpenGL projection (column-major, as PyBullet takes it) of pinhole intrinsics.

    Image rows run top to bottom as in OpenCV; the OpenGL clip y axis points up.  The
    principal-point terms are the ones that make PyBullet's TinyRenderer agree with the
    pinhole model in OpenCV's convention (pixel centres at integers), measured, not
    derived: ChArUco corners then reproject within 0.1 px and perceived object centroids
    have no bias (mean offset 0.05 / -0.04 mm on four paper cases; with the textbook
    half-pixel terms 0.44 / 0.33 mm).
    """
    w, h = k.width, k.height
    P = np.array([
        [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
        [0.0, 2 * k.fy / h, 2 * (k.cy + 1.0) / h - 1, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return P.T.reshape(-1).tolist()


def view_matrix(T_camera_in_world: np.ndarray) -> list[float]:
    """OpenGL view matrix of an OpenCV camera pose (x right, y down, z forward)."""
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera -> OpenGL camera axes
    V = flip @ np.linalg.inv(T_camera_in_world)
    return V.T.reshape(-1).tolist()


class SimCamera(Camera):
    def __init__(self, world_source, cfg: CameraConfig, sim: SimConfig, rng: np.random.Generator):
        self._world_source = world_source
        self.cfg = cfg
        self.sim = sim
        self.rng = rng
        self.world: SimWorld | None = None
        self.intrinsics = Intrinsics(cfg.width, cfg.height, cfg.fx, cfg.fy, cfg.cx, cfg.cy)

    def connect(self) -> None:
        self.world = self._world_source()
        self._connected = True

    def render(self, T_camera_in_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free colour (H, W, 3) uint8 and depth along z (H, W) float metres (inf = none)."""
        w = self.world
        k = self.intrinsics
        near, far = 0.05, 10.0
        renderer = p.ER_BULLET_HARDWARE_OPENGL if self.sim.renderer == "egl" else p.ER_TINY_RENDERER
        _, _, rgba, zbuf, _ = p.getCameraImage(
            k.width, k.height, viewMatrix=view_matrix(T_camera_in_world),
            projectionMatrix=projection_matrix(k, near, far), renderer=renderer,
            physicsClientId=w.client, **LIGHTING[self.sim.lighting])
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(k.height, k.width)
        z = far * near / (far - (far - near) * zbuf)
        z[zbuf >= 1.0 - 1e-9] = np.inf
        return np.ascontiguousarray(rgba[:, :, :3]), z

    def _noisy(self, z: np.ndarray) -> np.ndarray:
        c, s = self.cfg, self.sim
        z = z.copy()
        valid = np.isfinite(z) & (z >= c.min_depth_m) & (z <= c.max_depth_m)
        if s.depth_noise:
            sigma = z * z * s.depth_subpixel_px / (c.fx * s.depth_baseline_m)
            z = z + self.rng.standard_normal(z.shape) * np.where(valid, sigma, 0.0)
            zz = np.where(valid, z, 0.0)
            edge = np.zeros_like(valid)
            jump = 0.01
            edge[:, 1:] |= np.abs(np.diff(zz, axis=1)) > jump
            edge[:, :-1] |= np.abs(np.diff(zz, axis=1)) > jump
            edge[1:, :] |= np.abs(np.diff(zz, axis=0)) > jump
            edge[:-1, :] |= np.abs(np.diff(zz, axis=0)) > jump
            valid &= ~(edge & (self.rng.random(z.shape) < s.depth_edge_dropout))
        raw = np.round(np.where(valid, z, 0.0) / c.depth_scale_m)
        return np.clip(raw, 0, 65535).astype(np.uint16)

    def capture(self) -> Frame:
        self._require()
        w = self.world
        T_cam = w.link_T("camera_optical")
        color, z = self.render(T_cam)
        return Frame(color=color, depth_raw=self._noisy(z), depth_scale_m=self.cfg.depth_scale_m,
                     intrinsics=self.intrinsics, timestamp=w.time_s, camera="sim-d455")
