"""Frames of an emulated cell (``remp-robot emulate serve``) through ``rs.software_device``.

With ``realsense.frame_server: HOST:PORT`` the D455's driver (:class:`RealSenseCamera`)
takes its frames from the emulator's frame server instead of USB: each ``wait`` asks the
server for one frame (wire format ``remp-frames/1``: the line ``FRAME``, then one JSON
header line and the RGB8 and Z16 images), injects colour and depth into the two sensors of
a software device and returns the frameset its syncer matched, so the rest of the camera
path (``rs.align``, :func:`frameset_to_frame`) is the one the real camera takes.  The
device is built from the first frame's intrinsics (depth and colour share them: the
emulator renders both from one pinhole).

Every read has a bound (``frame_timeout_s``): a server that stops sending (the
``camera-stop`` fault, a dead emulator) is a ``RuntimeError`` the camera turns into its
"no frame within ... s" error; the connection is then dropped and opened again on the
next request, so a late answer is never taken for the next frame.
"""
from __future__ import annotations

import json
import logging
import socket
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from remp_robot.backends.interfaces import BackendError

log = logging.getLogger(__name__)

SERIAL = "EMULATED-D455"


class FrameServerClient:
    """One TCP connection to the frame server, reopened after any failure."""

    def __init__(self, address: str, timeout_s: float):
        self.address = address
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise BackendError(f"realsense.frame_server {address!r}: expected HOST:PORT, e.g. 127.0.0.5:50010")
        self.host, self.port = host, int(port)
        self.timeout_s = timeout_s
        self._sock: socket.socket | None = None
        self._buf = b""

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock, self._buf = None, b""

    def _read_until(self, n: int | None, deadline: float) -> bytes:
        """``n`` bytes, or (``n`` None) one line; bounded by ``deadline``."""
        while (b"\n" not in self._buf) if n is None else (len(self._buf) < n):
            left = deadline - time.monotonic()
            if left <= 0:
                raise socket.timeout()
            self._sock.settimeout(left)
            chunk = self._sock.recv(1 << 20)
            if not chunk:
                raise ConnectionResetError("the frame server closed the connection")
            self._buf += chunk
        if n is None:
            line, self._buf = self._buf.split(b"\n", 1)
            return line
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def fetch(self, timeout_s: float | None = None) -> tuple[dict, np.ndarray, np.ndarray]:
        t = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + t
        try:
            if self._sock is None:
                self._sock = socket.create_connection((self.host, self.port), timeout=t)
            self._sock.sendall(b"FRAME\n")
            head = json.loads(self._read_until(None, deadline))
            if "error" in head:
                raise RuntimeError(f"frame server {self.address}: {head['error']}")
            cb = self._read_until(int(head["color_bytes"]), deadline)
            db = self._read_until(int(head["depth_bytes"]), deadline)
        except socket.timeout:
            self.close()
            raise RuntimeError(f"no frame from the frame server at {self.address} within {t:g} s") from None
        except (OSError, ValueError) as e:
            self.close()
            raise RuntimeError(f"frame server at {self.address}: {e}") from None
        h, w = int(head["height"]), int(head["width"])
        color = np.frombuffer(cb, np.uint8).reshape(h, w, 3)
        depth = np.frombuffer(db, "<u2").reshape(h, w).astype(np.uint16)
        return head, color, depth


class SoftwareCamera:
    """A software device with a Z16 depth and an RGB8 colour stream of the server's size."""

    def __init__(self, rs, head: dict, fps: int):
        self.rs = rs
        w, h = int(head["width"]), int(head["height"])
        self.w, self.h = w, h
        intr = rs.intrinsics()
        intr.width, intr.height = w, h
        intr.fx, intr.fy, intr.ppx, intr.ppy = float(head["fx"]), float(head["fy"]), float(head["cx"]), float(head["cy"])
        intr.model = rs.distortion.none
        intr.coeffs = [0.0] * 5
        dev = rs.software_device()
        dev.register_info(rs.camera_info.serial_number, SERIAL)
        dev.register_info(rs.camera_info.name, "Emulated D455 (remp-robot emulate)")
        dev.register_info(rs.camera_info.usb_type_descriptor, "3.2")
        self.dev = dev
        self.ds, self.cs = dev.add_sensor("Depth"), dev.add_sensor("Color")
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp = rs.stream.depth, 0, 0, w, h, fps, 2
        vs.fmt, vs.intrinsics = rs.format.z16, intr
        self.dp = self.ds.add_video_stream(vs)
        self.ds.add_read_only_option(rs.option.depth_units, float(head["depth_scale_m"]))
        cs = rs.video_stream()
        cs.type, cs.index, cs.uid, cs.width, cs.height, cs.fps, cs.bpp = rs.stream.color, 0, 1, w, h, fps, 3
        cs.fmt, cs.intrinsics = rs.format.rgb8, intr
        self.cp = self.cs.add_video_stream(cs)
        e = rs.extrinsics()
        e.rotation, e.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0.0, 0.0, 0.0]
        self.dp.register_extrinsics_to(self.cp, e)
        dev.create_matcher(rs.matchers.default)
        self.sync = rs.syncer()
        self._k = 0
        self._keep: tuple | None = None

    def start(self) -> float:
        self.ds.open(self.dp)
        self.cs.open(self.cp)
        self.ds.start(self.sync)
        self.cs.start(self.sync)
        return float(self.ds.get_option(self.rs.option.depth_units))

    def inject(self, head: dict, color: np.ndarray, depth: np.ndarray, timeout_ms: int):
        """Push one depth + colour pair (again, until the syncer pairs them) and return it."""
        rs = self.rs
        self._keep = (np.ascontiguousarray(depth), np.ascontiguousarray(color))   # alive while librealsense reads
        deadline = time.monotonic() + timeout_ms / 1000.0
        while True:
            self._k += 1
            for sensor, prof, arr, bpp in ((self.ds, self.dp, self._keep[0], 2), (self.cs, self.cp, self._keep[1], 3)):
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = arr, bpp, self.w * bpp
                f.timestamp, f.domain, f.frame_number = self._k * 33.3, rs.timestamp_domain.hardware_clock, self._k
                f.profile = prof.as_video_stream_profile()
                sensor.on_video_frame(f)
            left = int((deadline - time.monotonic()) * 1000)
            if left <= 0:
                raise RuntimeError("the software device's syncer did not pair depth and colour")
            fs = self.sync.wait_for_frames(min(left, 500))
            if fs.size() == 2:
                return fs

    def stop(self) -> None:
        for s in (self.ds, self.cs):
            try:
                s.stop()
                s.close()
            except RuntimeError as e:
                log.debug("software sensor stop: %s", e)


class EmulatedCameraLink:
    """The camera driver's ``context_factory`` and ``source_factory`` for a frame server."""

    def __init__(self, address: str, timeout_s: float, fps: int):
        self.client = FrameServerClient(address, timeout_s)
        self.fps = fps
        self.camera: SoftwareCamera | None = None
        self._first: tuple | None = None

    def context(self) -> Any:
        import pyrealsense2 as rs

        try:
            self._first = self.client.fetch()
        except RuntimeError as e:
            raise BackendError(f"emulated camera: {e} (is `remp-robot emulate serve` running there?)") from None
        self.camera = SoftwareCamera(rs, self._first[0], self.fps)
        return SimpleNamespace(query_devices=lambda: [self.camera.dev])

    def source(self, rs, serial: str, settings, width: int, height: int) -> "EmulatedCameraLink":
        if self.camera is None or (self.camera.w, self.camera.h) != (width, height):
            got = "none" if self.camera is None else f"{self.camera.w}x{self.camera.h}"
            raise RuntimeError(f"the frame server sends {got} frames, the config asks for {width}x{height}")
        return self

    # the camera's source protocol
    def start(self) -> float:
        return self.camera.start()

    def wait(self, timeout_ms: int):
        if self._first is not None:
            head, color, depth = self._first
            self._first = None
        else:
            head, color, depth = self.client.fetch(timeout_ms / 1000.0)
        return self.camera.inject(head, color, depth, timeout_ms)

    def stop(self) -> None:
        if self.camera is not None:
            self.camera.stop()
        self.client.close()
