"""The arm in the viewer: its URDF and its frames from the joints, while it moves.

The URDF is the project's own (:func:`remp_robot.model.urdf.urdf_text`, written from
the UR5e's DH table, with the VGC-10 and the camera mount), made from the run's config (the
tool length, the cups, the calibrated ``cell.camera_in_flange``) and published on
``/robot_description`` so Foxglove's 3-D panel draws it (a URDF layer on that topic; the
default one also ships as ``remp_robot/data/ur5e_vgc10.urdf``).  Its links are placed by
``FrameTransforms`` on ``/tf``: ``base -> base_link -> shoulder_pan_link -> ... ->
wrist_3_link -> flange -> tcp`` (the tool) and ``flange -> camera_optical`` (the camera as
mounted, from the hand-eye calibration), each joint from the arm's measured angles.


:class:`ArmSampler` reads the arm on its own thread, :data:`RATE_HZ` times a second, and
publishes those transforms (while the arm stands still, once a second only): the sim's joints (``Robot.state()``, no I/O), or on the lab
cell RTDE's actual joints as the driver's own move loop last polled them
(``joints_seen``; the viewer never calls the driver, so it adds nothing to the robot's
link; between moves the arm stands still and nothing new is sent).  A failed read is
skipped, so it never stops or slows a motion.
"""
from __future__ import annotations

import logging
import threading
import time

import numpy as np

from remp_robot.model.urdf import DH_A, DH_ALPHA, DH_D, JOINT_NAMES, ToolGeometry, urdf_text
from remp_robot.config import Config
from remp_robot.model.transform import pose6_to_T

log = logging.getLogger(__name__)

RATE_HZ = 25.0
STILL_REFRESH_S = 1.0  # while the arm stands still its frames are sent again this often (a viewer that joins late)
URDF_NAME = "ur5e_vgc10.urdf"


def cell_urdf(cfg: Config) -> str:
    """The arm + VGC-10 + camera URDF for this config (the calibrated camera mount)."""
    tool = ToolGeometry(cfg.cell.tcp_length_m, cfg.gripper.cup_spacing_m, cfg.gripper.cup_radius_m)
    return urdf_text(tool, pose6_to_T(cfg.cell.camera_in_flange))


def _rz(q: float) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _origin(i: int) -> np.ndarray:
    """The fixed part before joint ``i`` (the URDF's joint origin): Tz(d) Tx(a) Rx(alpha) of DH row i-1."""
    T = np.eye(4)
    if i == 0:
        return T
    ca, sa = np.cos(DH_ALPHA[i - 1]), np.sin(DH_ALPHA[i - 1])
    T[:3, :3] = [[1, 0, 0], [0, ca, -sa], [0, sa, ca]]
    T[:3, 3] = [DH_A[i - 1], 0.0, DH_D[i - 1]]
    return T


def arm_links(q, cfg: Config) -> list[tuple[str, str, np.ndarray]]:
    """``(parent, child, T)`` for every link of the URDF at joint angles ``q`` (6,)."""
    out = [("base", "base_link", np.eye(4))]
    parent = "base_link"
    for i in range(6):
        child = f"{JOINT_NAMES[i]}_link"
        out.append((parent, child, _origin(i) @ _rz(float(q[i]))))
        parent = child
    out.append(("wrist_3_link", "flange", _origin(6)))
    tcp = np.eye(4)
    tcp[2, 3] = cfg.cell.tcp_length_m
    out.append(("flange", "tcp", tcp))
    out.append(("flange", "camera_optical", pose6_to_T(cfg.cell.camera_in_flange)))
    return out


class ArmSampler:
    """Publishes the arm's frames from ``robot.state().q`` on ``feed``'s ``/tf`` (a thread)."""

    def __init__(self, feed, robot, cfg: Config, rate_hz: float = RATE_HZ):
        self.feed, self.robot, self.cfg, self.period = feed, robot, cfg, 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="remp-arm-frames", daemon=True)
        self.samples = 0
        self.busy_s = 0.0  # wall time this thread spent reading the joints and sending frames

    def __enter__(self) -> "ArmSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def publish(self, q, t_ns: int | None = None) -> None:
        from remp_robot.session.view3d import cell_transforms

        t_ns = time.time_ns() if t_ns is None else t_ns
        self.feed.log("/tf", cell_transforms(self.cfg.cell.workspace_in_base, None, t_ns,
                                             links=arm_links(q, self.cfg)), t_ns)
        self.samples += 1

    def _joints(self):
        """The arm's joints now, or None.  A driver with ``joints_seen`` (the lab cell: RTDE's
        actual joints as its own move loop polled them) is only read from that, never called:
        the viewer adds no traffic on the robot's link."""
        seen = getattr(self.robot, "joints_seen", None)
        if seen is not None:
            got = seen()
            if got is None:
                return None
            q, at = got
            if at == self._last_at:
                return None  # nothing new since the last sample: the arm is not moving
            self._last_at = at
            return q
        return np.asarray(self.robot.state().q, float)

    def _run(self) -> None:
        failures = 0
        self._last_at = None
        sent, sent_at = None, 0.0
        while not self._stop.wait(self.period):
            tic = time.perf_counter()
            try:
                q = self._joints()
                if q is None or q.shape != (6,) or not np.all(np.isfinite(q)):
                    continue
                now = time.monotonic()
                if sent is not None and np.array_equal(q, sent) and now - sent_at < STILL_REFRESH_S:
                    continue  # standing still: nothing new for the viewer, no work taken from the run
                self.publish(q)
                sent, sent_at = q.copy(), now
            except Exception as e:  # noqa: BLE001 - a viewer's read must never break the run
                failures += 1
                if failures == 1:
                    log.debug("arm frames: cannot read the joints (%s); trying on", e)
            finally:
                self.busy_s += time.perf_counter() - tic
