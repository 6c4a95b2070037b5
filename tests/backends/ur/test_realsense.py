"""RealSenseCamera: no camera -> a quick clear error; frames from an ``rs.software_device``
(a software depth + colour sensor) through the camera's capture path and ``rs.align``."""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2")

from remp_robot.backends.interfaces import BackendError  # noqa: E402
from remp_robot.backends.ur.realsense import RealSenseCamera  # noqa: E402
from remp_robot.config import CameraConfig, RealSenseConfig, load_config  # noqa: E402
from remp_robot.errors import ConfigError  # noqa: E402

W, H = 64, 48


def test_missing_camera_is_a_clear_error_within_seconds():
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense is plugged in here")
    cam = RealSenseCamera(RealSenseConfig(), CameraConfig())
    t0 = time.monotonic()
    with pytest.raises(BackendError, match=r"no RealSense camera found .*plug the D455 into a USB 3 port"):
        cam.connect()
    assert time.monotonic() - t0 < 5.0
    assert not cam.is_connected


def test_the_visual_preset_is_validated_in_the_config():
    with pytest.raises(ConfigError, match=r"realsense.visual_preset.*'high_accuracy'"):
        load_config(None, ["realsense.visual_preset=sharp"])


def _intr(fx: float) -> "rs.intrinsics":
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = W, H, fx, fx, W / 2, H / 2
    i.model = rs.distortion.none
    i.coeffs = [0.0] * 5
    return i


class SoftwareD455:
    """A software device with a Z16 depth and an RGB8 colour sensor; ``wait`` pushes one
    depth + colour pair into a syncer and returns the matched frameset."""

    def __init__(self, depth_mm: np.ndarray, rgb: np.ndarray, depth_fx=50.0, color_fx=55.0, serial="SW123"):
        self.depth, self.rgb = depth_mm, rgb
        dev = rs.software_device()
        dev.register_info(rs.camera_info.serial_number, serial)
        dev.register_info(rs.camera_info.usb_type_descriptor, "3.2")
        self.dev = dev
        self.ds, self.cs = dev.add_sensor("Depth"), dev.add_sensor("Color")
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp = rs.stream.depth, 0, 0, W, H, 30, 2
        vs.fmt, vs.intrinsics = rs.format.z16, _intr(depth_fx)
        self.dp = self.ds.add_video_stream(vs)
        self.ds.add_read_only_option(rs.option.depth_units, 0.001)
        cs = rs.video_stream()
        cs.type, cs.index, cs.uid, cs.width, cs.height, cs.fps, cs.bpp = rs.stream.color, 0, 1, W, H, 30, 3
        cs.fmt, cs.intrinsics = rs.format.rgb8, _intr(color_fx)
        self.cp = self.cs.add_video_stream(cs)
        e = rs.extrinsics()
        e.rotation, e.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0.0, 0.0, 0.0]
        self.dp.register_extrinsics_to(self.cp, e)
        dev.create_matcher(rs.matchers.default)
        self.sync = rs.syncer()
        self.k = 0
        self.started = False

    # the camera's source protocol
    def __call__(self, rs_module, serial, settings, width, height):
        assert serial == "SW123"
        return self

    def start(self) -> float:
        self.ds.open(self.dp)
        self.cs.open(self.cp)
        self.ds.start(self.sync)
        self.cs.start(self.sync)
        self.started = True
        return float(self.ds.get_option(rs.option.depth_units))

    def wait(self, timeout_ms: int):
        while True:
            for sensor, prof, arr, bpp in ((self.ds, self.dp, self.depth, 2), (self.cs, self.cp, self.rgb, 3)):
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = arr, bpp, W * bpp
                f.timestamp, f.domain, f.frame_number = self.k * 33.3, rs.timestamp_domain.hardware_clock, self.k
                f.profile = prof.as_video_stream_profile()
                sensor.on_video_frame(f)
            self.k += 1
            fs = self.sync.wait_for_frames(timeout_ms)
            if fs.size() == 2:
                return fs

    def stop(self) -> None:
        for s in (self.ds, self.cs):
            s.stop()
            s.close()


def test_capture_from_a_software_device_aligns_depth_to_colour():
    depth = np.full((H, W), 800, np.uint16)       # a wall 0.8 m away
    depth[:, : W // 4] = 0                        # no reading on the left
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 10, 30
    sw = SoftwareD455(depth, rgb)
    cam = RealSenseCamera(RealSenseConfig(warmup_frames=2), CameraConfig(width=W, height=H), source_factory=sw,
                          context_factory=lambda: SimpleNamespace(query_devices=lambda: [sw.dev]))
    with cam:
        assert sw.started and cam.serial == "SW123"
        frame = cam.capture()
    assert frame.color.shape == (H, W, 3) and frame.color.dtype == np.uint8
    assert tuple(frame.color[H // 2, W // 2]) == (200, 10, 30)          # RGB order kept
    assert frame.depth_raw.dtype == np.uint16 and frame.depth_raw.shape == (H, W)
    assert frame.depth_scale_m == pytest.approx(0.001)
    assert frame.depth_m[H // 2, W // 2] == pytest.approx(0.8, abs=0.002)
    assert frame.depth_raw[H // 2, 0] == 0 and np.isnan(frame.depth_m[H // 2, 0])
    # intrinsics are the colour stream's (fx 55), not the depth stream's (fx 50)
    k = frame.intrinsics
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (W, H, 55.0, 55.0, W / 2, H / 2)
    # aligned to the longer colour focal length, the wall's no-reading band narrows: the
    # depth column at W/4 (left edge of the wall) maps to x = cx - (cx - W/4) * 55/50
    edge = int(np.argmax(frame.depth_raw[H // 2] > 0))
    assert edge == pytest.approx(W / 2 - (W / 2 - W / 4) * 55 / 50, abs=1.5)
    assert frame.camera == "d455" and frame.extra["serial"] == "SW123"


def test_wrong_serial_lists_the_connected_cameras():
    sw = SoftwareD455(np.zeros((H, W), np.uint16), np.zeros((H, W, 3), np.uint8))
    cam = RealSenseCamera(RealSenseConfig(serial="999"), source_factory=sw,
                          context_factory=lambda: SimpleNamespace(query_devices=lambda: [sw.dev]))
    with pytest.raises(BackendError, match=r"RealSense 999 not found; connected: SW123 \(USB 3.2\)"):
        cam.connect()
