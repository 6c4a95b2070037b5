"""The wrist RealSense D455 through pyrealsense2: depth aligned to colour, one grab a frame.

``connect`` first asks ``rs.context().query_devices()`` (milliseconds): with no camera
it raises a clear :class:`BackendError` at once, instead of ``pipeline.start()``'s
15-second wait for "No device connected".  It then starts depth (Z16) and colour
(RGB8) at the configured resolution and frame rate, sets the depth sensor's visual
preset (``high_accuracy`` by default), reads the device's depth scale, and drops a few
frames while auto-exposure settles.

``capture`` waits for one frameset (bounded by ``frame_timeout_s``), aligns depth to
the colour stream (``rs.align(rs.stream.color)``) and returns a :class:`Frame` with
the colour stream's intrinsics (after alignment the depth has the colour camera's
geometry), ``depth_raw`` as uint16 in units of the device's depth scale, RGB colour,
and the frameset's timestamp.  :func:`frameset_to_frame` is that conversion, shared
with the tests, which feed it from an ``rs.software_device``.

The colour intrinsics are taken as pinhole: the D455's colour stream reports Brown-
Conrady coefficients that are near zero; ``Frame.extra["distortion"]`` carries them
for whoever wants to undistort.
"""
from __future__ import annotations

import logging
import time
from typing import Any, Callable

import numpy as np

from remp_robot.backends.interfaces import BackendError, Camera
from remp_robot.config import CameraConfig, RealSenseConfig
from remp_robot.model.frame import Frame, Intrinsics

log = logging.getLogger(__name__)

def frameset_to_frame(frames: Any, align: Any, depth_scale_m: float, camera: str) -> Frame:
    """An ``rs.composite_frame`` (depth + colour) to a :class:`Frame`, depth aligned to colour.

    ``align`` is an ``rs.align(rs.stream.color)``.  The arrays are copied out of the
    librealsense buffers (which are recycled)."""
    aligned = align.process(frames)
    depth = aligned.get_depth_frame()
    color = aligned.get_color_frame()
    if not depth or not color:
        raise BackendError(f"RealSense {camera}: the frameset lacks a {'depth' if not depth else 'colour'} frame")
    prof = color.get_profile().as_video_stream_profile()
    k = prof.get_intrinsics()
    rgb = np.array(np.asanyarray(color.get_data()), dtype=np.uint8, copy=True)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise BackendError(f"RealSense {camera}: colour frame of shape {rgb.shape}, expected (H, W, 3) RGB8")
    d = np.array(np.asanyarray(depth.get_data()), dtype=np.uint16, copy=True)
    return Frame(
        color=rgb, depth_raw=d, depth_scale_m=float(depth_scale_m),
        intrinsics=Intrinsics(int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.ppx), float(k.ppy)),
        timestamp=float(aligned.get_timestamp()) / 1000.0, camera=camera,
        extra={"frame_number": int(aligned.get_frame_number()), "distortion": [float(c) for c in k.coeffs]},
    )


class _PipelineSource:
    """The real stream: an ``rs.pipeline`` on one device."""

    def __init__(self, rs, serial: str, s: RealSenseConfig, width: int, height: int):
        self.rs, self.serial, self.s, self.width, self.height = rs, serial, s, width, height
        self.pipe = None

    def start(self) -> float:
        rs, s = self.rs, self.s
        self.pipe = rs.pipeline()
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, s.fps)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, s.fps)
        profile = self.pipe.start(cfg)
        sensor = profile.get_device().first_depth_sensor()
        if s.visual_preset is not None and sensor.supports(rs.option.visual_preset):
            sensor.set_option(rs.option.visual_preset, float(int(getattr(rs.rs400_visual_preset, s.visual_preset))))
        return float(sensor.get_depth_scale())

    def wait(self, timeout_ms: int):
        return self.pipe.wait_for_frames(timeout_ms)

    def stop(self) -> None:
        if self.pipe is not None:
            self.pipe.stop()
            self.pipe = None


class RealSenseCamera(Camera):
    """A :class:`Camera` on a RealSense (D455): ``settings`` is the config's ``realsense``
    section, the resolution comes from ``camera``.  ``source_factory(rs, serial, settings,
    width, height)`` may replace the pipeline (tests); it needs ``start() -> depth scale``,
    ``wait(timeout_ms) -> frameset`` and ``stop()``."""

    def __init__(self, settings: RealSenseConfig = RealSenseConfig(), camera: CameraConfig = CameraConfig(),
                 source_factory: Callable[..., Any] | None = None, context_factory: Callable[[], Any] | None = None):
        self.settings = settings
        self.width, self.height = camera.width, camera.height
        if settings.frame_server and source_factory is None and context_factory is None:
            from remp_robot.backends.ur.frame_source import EmulatedCameraLink

            link = EmulatedCameraLink(settings.frame_server, settings.frame_timeout_s, settings.fps)
            source_factory, context_factory = link.source, link.context
        self._source_factory = source_factory
        self._context_factory = context_factory
        self._source = None
        self._align = None
        self.depth_scale_m: float | None = None
        self.serial: str | None = None

    def _find_device(self, rs) -> str:
        s = self.settings
        ctx = self._context_factory() if self._context_factory else rs.context()
        devices = list(ctx.query_devices())
        if not devices:
            raise BackendError("no RealSense camera found (rs.context().query_devices() is empty): plug the D455 "
                               "into a USB 3 port (blue) with a USB 3 cable, and check `rs-enumerate-devices`")
        found = []
        for dev in devices:
            serial = dev.get_info(rs.camera_info.serial_number)
            usb = dev.get_info(rs.camera_info.usb_type_descriptor) if dev.supports(rs.camera_info.usb_type_descriptor) else "?"
            found.append((serial, usb))
            if s.serial is None or serial == s.serial:
                if usb.startswith("2"):
                    log.warning("RealSense %s is on USB %s: %dx%d@%d may not be available", serial, usb,
                                self.width, self.height, s.fps)
                return serial
        raise BackendError(f"RealSense {s.serial} not found; connected: "
                           + ", ".join(f"{sn} (USB {u})" for sn, u in found))

    def connect(self) -> None:
        if self._connected:
            return
        s = self.settings
        try:
            import pyrealsense2 as rs
        except ImportError:
            from remp_robot.errors import missing_extra

            raise BackendError(missing_extra("the RealSense camera", "pyrealsense2", "lab")) from None
        self.serial = self._find_device(rs)
        factory = self._source_factory or _PipelineSource
        source = factory(rs, self.serial, s, self.width, self.height)
        try:
            self.depth_scale_m = source.start()
        except RuntimeError as e:
            raise BackendError(f"RealSense {self.serial}: cannot start depth + colour at {self.width}x{self.height}@{s.fps}: "
                               f"{str(e).strip()}") from None
        self._source = source
        self._align = rs.align(rs.stream.color)
        self._connected = True
        try:
            for _ in range(s.warmup_frames):
                self._wait()
        except BackendError:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        if self._source is not None:
            try:
                self._source.stop()
            except RuntimeError as e:
                log.debug("stop: %s", e)
        self._source = None
        self._connected = False

    def _wait(self):
        try:
            return self._source.wait(int(self.settings.frame_timeout_s * 1000))
        except RuntimeError as e:
            raise BackendError(f"RealSense {self.serial}: no frame within {self.settings.frame_timeout_s:g} s "
                               f"({str(e).strip()})") from None

    def capture(self) -> Frame:
        self._require()
        t = time.time()
        frame = frameset_to_frame(self._wait(), self._align, self.depth_scale_m, self.settings.name)
        frame.extra.setdefault("host_time_s", t)
        frame.extra.setdefault("serial", self.serial)
        return frame
