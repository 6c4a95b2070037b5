"""The RTDE watchdog's kicks come from the control interface's own process.

Issue 12's spurious stop: at a 1 Hz watchdog the controller stopped a move although the
driver was alive, because every kick was one step of the driver's poll loop (a poll
exchange with each child, the grip read, a sleep) and one wake-up of the driver and of
the child; a poll that waited ~1 s (a loaded machine; a grip read up to its Modbus
timeout) starved the watchdog.  Now the child kicks on a schedule of its own, renewed by
every message of the driver (a lease), and the driver's loop only polls.

The schedule is tested on a given clock; the whole path on the emulated controller:
a grip read that stalls the driver's loop for 1.5 watchdog periods leaves the move
running (before: the controller stopped it), and a driver that goes quiet is still
stopped by the controller once its lease is over.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from remp_robot.backends.ur.rtde_child import Kicker, KickSchedule


pytestmark = pytest.mark.slow  # real-time watchdog periods: started first when run in parallel


# --- the schedule, on a given clock ---------------------------------------------------------
def test_kicks_are_due_every_interval_while_the_lease_lasts():
    s = KickSchedule()
    assert not s.due(0.0)                              # not armed
    s.arm(0.125, 1.0, now=0.0)
    assert s.due(0.0)
    s.sent(0.0)
    assert not s.due(0.1)
    assert s.due(0.125)
    s.sent(0.125)
    assert s.due(0.95)                                 # no renewal since 0: still inside the lease
    assert not s.due(1.01)                             # the driver said nothing for a lease: no kicks


def test_each_message_of_the_driver_renews_the_lease():
    s = KickSchedule()
    s.arm(0.125, 1.0, now=0.0)
    s.renew(0.9)
    s.sent(1.3)
    assert s.due(1.5)
    assert not s.due(1.95)                             # last renewal 0.9 + 1.0


def test_a_command_counts_as_a_kick():
    """A command is an input package too (and right after one, ur-rtde's kick would spin
    until the script is ready again): the next kick comes an interval after it."""
    s = KickSchedule()
    s.arm(0.125, 1.0, now=0.0)
    s.sent(0.05)                                       # e.g. setWatchdog
    assert not s.due(0.1)
    assert s.due(0.18)


def test_disarmed_means_no_kicks():
    s = KickSchedule()
    s.arm(0.125, 1.0, now=0.0)
    s.arm(0.0, 0.0, now=0.5)
    assert not s.due(0.5) and not s.due(10.0)


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _FakeControl:
    def __init__(self):
        self.kicks = 0
        self.changed = threading.Condition()

    def kickWatchdog(self) -> bool:
        with self.changed:
            self.kicks += 1
            self.changed.notify_all()
        return True

    def wait_kicks(self, n: int, bound_s: float = 10.0) -> int:
        with self.changed:
            self.changed.wait_for(lambda: self.kicks >= n, bound_s)
            return self.kicks


def test_the_kicker_kicks_with_no_call_of_the_driver():
    """Nothing but the arm call: the kicks follow the (given) clock alone."""
    iface, clock = _FakeControl(), _Clock()
    k = Kicker(iface, threading.Lock(), clock=clock)
    try:
        k.arm(0.125, 1.0)
        assert iface.wait_kicks(1) == 1
        clock.t = 0.13
        assert iface.wait_kicks(2) == 2
        clock.t = 0.26
        assert iface.wait_kicks(3) == 3
    finally:
        k.close()


# --- the whole path on the emulated controller --------------------------------------------------
@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    pytest.importorskip("rtde_control")
    from remp_robot.model.io import scene_to_dict, write_json
    from tests.conftest import make_scene, obj, rect
    from tests.emulator.support import Emulator

    tmp = tmp_path_factory.mktemp("emu")
    scene = make_scene(obj("box", rect(0.08, 0.06), [0.60, 0.40, 0.0], [0.60, 0.40, 0.0]))
    path = tmp / "scene.json"
    write_json(path, scene_to_dict(scene))
    e = Emulator(path, tmp)
    e.start()
    yield e
    e.stop()


def _robot(host: str, watchdog_hz: float):
    from remp_robot.backends.ur.arm import URRobot
    from remp_robot.config import URConfig

    r = URRobot(URConfig(host=host, watchdog_hz=watchdog_hz), tcp_length_m=0.16)
    r.connect()
    return r


def test_a_grip_read_that_stalls_the_loop_for_longer_than_a_period_does_not_stop_the_move(emu):
    """Before: the loop kicked between its reads, so no kick for 1.5 s and the controller stopped
    the move.  The stall is inside the kicks' lease (two periods)."""
    from remp_robot.backends.commands import MoveLinear, Status

    robot = _robot(emu.host, watchdog_hz=1.0)
    try:
        p = np.asarray(robot.state().tcp_pose_in_base, float)
        p[0] += 0.08
        stalls = []

        def slow_grip_read():                 # a Modbus read that takes 1.5 watchdog periods
            if not stalls:
                stalls.append(1)
                time.sleep(1.5)
            return None

        res = robot.move_linear(MoveLinear((tuple(p),), speed_m_s=0.02, accel_m_s2=0.5, blend_m=0.0),
                                watch=slow_grip_read)
        assert stalls
        assert res.status is Status.OK, res.message
        st = emu.state()
        assert not any("RTDE watchdog" in e for e in st["events"]), st["events"]
    finally:
        robot.disconnect()


def test_a_driver_that_goes_quiet_is_stopped_by_the_controller_after_its_lease(emu):
    """The child kicks only while the driver talks to it: a hung driver (its process alive,
    its loop not) is stopped like a silent link, one lease plus one watchdog period late."""
    pytest.importorskip("rtde_control")
    from remp_robot.backends.ur.rtde_host import HostedInterface

    rr = HostedInterface("receive", emu.host, call_timeout_s=5.0)
    rc = HostedInterface("control", emu.host, call_timeout_s=5.0)
    try:
        q0 = np.asarray(rr.getActualQ(), float)
        q1 = q0.copy()
        q1[0] += 1.0
        assert rc.moveJ(q1.tolist(), 0.2, 1.0, True)        # ~5 s
        assert rc.setWatchdog(2.0)
        rc.watchdog_kicks(0.0625, 0.5)
        for _ in range(10):                                # the driver polls for a while: kicked, running
            assert rc.isProgramRunning()
            time.sleep(0.05)
        st = emu.state()
        assert st["program_running"]
        stops_before = sum("RTDE watchdog" in e for e in st["events"])
        # now the driver says nothing: the kicks end with the lease, the watchdog stops the arm
        st = emu.wait_for(lambda s: not s["program_running"], 4.0, "the watchdog's stop")
        assert sum("RTDE watchdog" in e for e in st["events"]) == stops_before + 1, st["events"]
        assert abs(np.asarray(st["q"])[0] - q1[0]) > 0.2      # stopped well before the move's end
    finally:
        for iface in (rc, rr):
            iface.kill()
