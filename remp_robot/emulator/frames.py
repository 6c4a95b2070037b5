"""The wrist camera's frames over TCP, rendered from the sim world where the arm is.

Wire format (``remp-frames/1``; the lab side's reader is
``remp_robot.backends.ur.frame_source``): the client sends the line ``FRAME``; the
server answers one JSON line (``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``,
``depth_scale_m``, ``timestamp``, ``frame_number``, ``color_bytes``, ``depth_bytes``)
followed by the colour image (RGB8, row-major) and the depth image (Z16, little endian,
in units of ``depth_scale_m``, 0 = no reading).  The lab side feeds both into an
``rs.software_device``, so the camera's RealSense code path (syncer, ``rs.align``)
runs as with the D455.

The noise-free render is cached while the arm and the objects stand still (a render at
1280x720 takes ~0.1-0.3 s here); depth noise is drawn for every frame.  ``stop()`` is
the ``camera-stop`` fault: requests are read and never answered.
"""
from __future__ import annotations

import json
import logging
import select
import socket
import threading
import time

import numpy as np
import pybullet as p

from remp_robot import procs
from remp_robot.backends.sim.camera import SimCamera
from remp_robot.backends.sim.world import SimWorld

log = logging.getLogger(__name__)

FRAMES_PORT = 50010


def _render_worker(conn, scene_doc: dict, cfg_doc: dict) -> None:
    """A process of its own with a copy of the world: poses in, a noise-free render out.
    (PyBullet's renderer holds the GIL for the whole render: in the emulator's process it
    would stall the RTDE streams for seconds on a loaded box.)"""
    import pybullet as pb

    from remp_robot.config import Config
    from remp_robot.model.io import scene_from_dict

    scene = scene_from_dict(scene_doc)
    cfg = Config.model_validate(cfg_doc)
    world = SimWorld(scene, scene.start_state, cfg)
    cam = SimCamera(lambda: world, cfg.camera, cfg.sim, np.random.default_rng(0))
    cam.connect()
    conn.send("ready")
    while True:
        req = conn.recv()
        if req is None:
            break
        q, bodies, T_cam = req
        world.set_arm(q, np.zeros(6))
        for oid, (pos, orn) in bodies.items():
            pb.resetBasePositionAndOrientation(world.objects[oid].body, pos, orn, physicsClientId=world.client)
        color, z = cam.render(np.asarray(T_cam))
        conn.send((color, z.astype(np.float32)))
    world.close()


class RenderProcess:
    """The render worker: started once, asked per frame, ended with the emulator."""

    def __init__(self, scene, cfg):
        import multiprocessing as mp

        from remp_robot.model.io import scene_to_dict

        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_render_worker, args=(child, scene_to_dict(scene), cfg.model_dump()),
                                daemon=True, name="emulator-render")
        self.proc.start()

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        if not self.conn.poll(timeout_s) or self.conn.recv() != "ready":
            raise RuntimeError(f"the render process did not start within {timeout_s:g} s")

    def close(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        procs.stop([procs.Child(self.proc)], 3.0)


class FrameSource:
    """Renders frames of the world from the camera link (poses read with the world's lock
    held; the render itself in the :class:`RenderProcess`)."""

    def __init__(self, world: SimWorld, camera: SimCamera, lock: threading.RLock, renderer: RenderProcess):
        self.world, self.camera, self.lock = world, camera, lock
        self.renderer = renderer
        self._cache_key: tuple | None = None
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.frame_number = 0
        self.stopped_until = 0.0

    def _key(self) -> tuple:
        w = self.world
        T = w.link_T("camera_optical")
        poses = w.object_poses()
        return (tuple(np.round(T[:3, :].ravel(), 5)),
                tuple((k, *np.round(v, 5)) for k, v in sorted(poses.items())))

    def frame(self) -> tuple[dict, bytes, bytes]:
        with self.lock:
            key = self._key()
            fresh = key != self._cache_key or self._cache is None
            if fresh:
                T_cam = self.world.link_T("camera_optical")
                q = self.world.arm_q().tolist()
                bodies = {oid: p.getBasePositionAndOrientation(so.body, physicsClientId=self.world.client)
                          for oid, so in self.world.objects.items()}
        if fresh:       # outside the lock: the controller runs on
            self.renderer.conn.send((q, bodies, T_cam))
            if not self.renderer.conn.poll(60.0):
                raise RuntimeError("the render process did not answer")
            color, z = self.renderer.conn.recv()
            with self.lock:
                self._cache, self._cache_key = (color, z.astype(np.float64)), key
        with self.lock:
            color, z = self._cache
            depth = self.camera._noisy(z)
            self.frame_number += 1
            k = self.camera.intrinsics
            head = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                    "depth_scale_m": self.camera.cfg.depth_scale_m, "timestamp": time.time(),
                    "frame_number": self.frame_number}
        cb = np.ascontiguousarray(color, dtype=np.uint8).tobytes()
        db = np.ascontiguousarray(depth, dtype="<u2").tobytes()
        head.update(color_bytes=len(cb), depth_bytes=len(db))
        return head, cb, db

    def stop(self, seconds: float | None) -> None:
        self.stopped_until = time.monotonic() + (seconds if seconds else 1e9)

    @property
    def stopped(self) -> bool:
        return time.monotonic() < self.stopped_until

    def handle(self, conn: socket.socket, stop: threading.Event) -> None:
        buf = b""
        while not stop.is_set():
            r, _, _ = select.select([conn], [], [], 0.1)
            if not r:
                continue
            chunk = conn.recv(4096)
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                if line.strip() != b"FRAME":
                    conn.sendall(json.dumps({"error": f"unknown request {line[:40]!r}"}).encode() + b"\n")
                    continue
                if self.stopped:
                    continue            # the camera stopped streaming: never answered
                head, cb, db = self.frame()
                conn.sendall(json.dumps(head).encode() + b"\n" + cb + db)
