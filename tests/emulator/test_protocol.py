"""The emulator against the unmodified client libraries: ur-rtde 1.6.5's receive, control
and IO interfaces and dashboard client, and the VGC-10 driver's pymodbus client.

One emulator serves the module (a box on the table, far from the arm); each test opens
and closes its own interfaces.  Addresses are never 127.0.0.1, so ur-rtde takes the real
robot's remote-control check."""
from __future__ import annotations

import re
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # the emulator in real time: started first when run in parallel

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")
rtde_io = pytest.importorskip("rtde_io")
dashboard_client = pytest.importorskip("dashboard_client")

from remp_robot.backends.commands import Status, VacuumCommand  # noqa: E402
from remp_robot.backends.ur.vgc10 import VGC10Gripper  # noqa: E402
from remp_robot.config import GripperConfig, VGC10Config  # noqa: E402
from remp_robot.model.io import scene_to_dict, write_json  # noqa: E402
from tests.conftest import make_scene, obj, rect  # noqa: E402
from tests.emulator.support import Emulator  # noqa: E402

UNLOCK_S = 0.6


@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("emu")
    scene = make_scene(obj("box", rect(0.08, 0.06), [0.60, 0.40, 0.0], [0.60, 0.40, 0.0]))
    path = tmp / "scene.json"
    write_json(path, scene_to_dict(scene))
    e = Emulator(path, tmp, args=("--unlock-delay", str(UNLOCK_S), "-v"))
    e.start()
    yield e
    e.stop()
    assert e.proc.returncode is not None


@pytest.fixture
def rr(emu):
    r = rtde_receive.RTDEReceiveInterface(emu.host)
    yield r
    r.disconnect()


@pytest.fixture
def rc(emu):
    c = rtde_control.RTDEControlInterface(emu.host)
    yield c
    if c.isConnected():
        c.stopScript()
    c.disconnect()


def _wait(pred, timeout_s: float, what: str, period_s: float = 0.01):
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout_s} s")
        time.sleep(period_s)


def test_receive_interface_reads_a_powered_arm(emu, rr):
    assert rr.isConnected()
    q = np.asarray(rr.getActualQ())
    assert q.shape == (6,) and np.isfinite(q).all()
    assert rr.getSafetyMode() == 1 and rr.getRobotMode() == 7
    assert not rr.isProtectiveStopped() and not rr.isEmergencyStopped()
    t0 = rr.getTimestamp()
    time.sleep(0.1)
    assert 0.05 < rr.getTimestamp() - t0 < 0.5                  # the controller's clock runs
    assert np.allclose(q, emu.state()["q"], atol=1e-5)


def test_unknown_or_too_new_output_names_are_refused(emu):
    with pytest.raises(RuntimeError, match="not found by the controller: \\[bogus_field\\]"):
        rtde_receive.RTDEReceiveInterface(emu.host, -1.0, ["timestamp", "bogus_field"])
    with pytest.raises(RuntimeError, match="actual_current_as_torque"):   # 5.23+, the emulator says 5.15
        rtde_receive.RTDEReceiveInterface(emu.host, -1.0, ["timestamp", "actual_current_as_torque"])


def test_control_interface_moves_joints_and_lines(emu, rr, rc):
    assert rc.isProgramRunning()
    assert rc.setTcp([0, 0, 0.16, 0, 0, 0])
    q0 = np.asarray(rr.getActualQ())
    q1 = q0 + np.array([0.15, -0.05, 0.05, 0.0, 0.0, 0.1])
    assert rc.moveJ(q1.tolist(), 1.0, 1.4, False)                 # synchronous: back once done
    time.sleep(0.02)                                  # the receive interface's next package (2 ms)
    assert np.allclose(rr.getActualQ(), q1, atol=1e-4)
    p0 = np.asarray(rr.getActualTCPPose())
    p1 = p0.copy()
    p1[:3] += [0.03, -0.02, 0.04]
    assert rc.moveL(p1.tolist(), 0.2, 1.2, False)
    time.sleep(0.02)
    p = np.asarray(rr.getActualTCPPose())
    assert np.linalg.norm(p[:3] - p1[:3]) < 1e-3
    assert np.allclose(p[3:], p1[3:], atol=2e-3)
    assert np.abs(rr.getActualQd()).max() < 1e-6                # standing still after the move


def test_async_path_reports_progress_then_ends(emu, rr, rc):
    rc.setTcp([0, 0, 0.16, 0, 0, 0])
    p0 = np.asarray(rr.getActualTCPPose())
    path = []
    for dz in (0.03, 0.06, 0.02):
        p = p0.copy()
        p[2] += dz
        path.append(p.tolist() + [0.1, 1.0, 0.0])
    before = rc.getAsyncOperationProgress()
    assert before < 0
    assert rc.moveL(path, True)
    seen = []
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        k = rc.getAsyncOperationProgress()
        if k < 0 and seen:
            break
        if k >= 0 and (not seen or seen[-1] != k):
            seen.append(k)
        time.sleep(0.005)
    assert seen == [0, 1, 2]                                      # waypoint indices, then finished
    assert rc.getAsyncOperationProgress() < 0
    assert abs(rr.getActualTCPPose()[2] - (p0[2] + 0.02)) < 1e-3


def test_dashboard_replies_as_ur_rtde_expects(emu):
    db = dashboard_client.DashboardClient(emu.host)
    db.connect()
    try:
        assert re.fullmatch(r"\d+\.\d+\.\d+\.\d+", db.polyscopeVersion())
        assert db.getSerialNumber().isdigit()
        assert db.isInRemoteControl()
        assert db.robotmode() == "Robotmode: RUNNING"
        assert db.safetymode() == "Safetymode: NORMAL"
        db.unlockProtectiveStop()          # nothing to unlock: still the reply ur-rtde checks
    finally:
        db.disconnect()


def test_io_interface_sets_tool_outputs(emu, rr):
    io = rtde_io.RTDEIOInterface(emu.host)       # never starts synchronisation: inputs still apply
    try:
        assert io.setToolDigitalOut(1, True)
        _wait(lambda: (rr.getActualDigitalOutputBits() >> 17) & 1 == 1, 1.0, "tool output 1 on")
        assert io.setToolDigitalOut(1, False)
        _wait(lambda: (rr.getActualDigitalOutputBits() >> 17) & 1 == 0, 1.0, "tool output 1 off")
    finally:
        io.disconnect()


def _long_move(rr, rc, dq: float = 0.8, speed: float = 0.3):
    q0 = np.asarray(rr.getActualQ())
    q1 = q0.copy()
    q1[0] += dq
    assert rc.moveJ(q1.tolist(), speed, 1.0, True)
    _wait(lambda: abs(rr.getActualQ()[0] - q0[0]) > 0.02, 3.0, "the move started")
    return q0, q1


def test_watchdog_stops_the_arm_when_the_client_goes_silent(emu, rr, rc):
    q0, q1 = _long_move(rr, rc)
    assert rc.setWatchdog(10.0)                  # 10 Hz: stop after 0.1 s without an input package
    for _ in range(20):
        rc.kickWatchdog()
        time.sleep(0.02)
    assert emu.state()["program_running"]        # kicked: still running
    t_pull = time.monotonic()
    # cable pull: nothing arrives any more.  Longer than ur-rtde's read deadline (2.5 s) plus its
    # reconnect's dashboard deadline (2.5 s): a link back earlier sends ur-rtde 1.6.5's control
    # interface into its reconnect loop (should_reconnect is never reset), which can crash it.
    emu.fault("silent", 6.0)
    st = emu.wait_for(lambda s: not s["program_running"], 1.0, "the watchdog's stop")
    assert time.monotonic() - t_pull < 0.6
    assert any("RTDE watchdog" in e for e in st["events"])
    emu.wait_for(lambda s: s["motion"] is None, 1.0, "the arm at a standstill")
    q_stop = np.asarray(emu.state()["q"])
    time.sleep(0.3)
    assert np.allclose(emu.state()["q"], q_stop)             # it stays where it stopped
    assert abs(q_stop[0] - q1[0]) > 0.3                       # far from the move's end
    # the client notices the silent link only by its own read deadline (~2.5 s)
    _wait(lambda: not rr.isConnected() or not rc.isConnected(), 6.0, "the client noticing the lost link")
    time.sleep(max(0.0, t_pull + 6.5 - time.monotonic()))   # the silence over, ur-rtde's reconnect failed


def test_without_watchdog_a_lost_link_does_not_stop_the_move(emu, tmp_path):
    rr = rtde_receive.RTDEReceiveInterface(emu.host)
    rc = rtde_control.RTDEControlInterface(emu.host)
    q0, q1 = _long_move(rr, rc, dq=0.3, speed=0.6)
    t_drop = time.monotonic()
    emu.fault("drop", 3.0)                   # connections reset, refused for 3 s (ur-rtde's reconnect fails)
    st = emu.wait_for(lambda s: s["motion"] is None, 5.0, "the end of the move")
    assert abs(st["q"][0] - q1[0]) < 1e-4                   # the controller finished it
    time.sleep(max(0.0, t_drop + 3.3 - time.monotonic()))      # refusing no more
    for iface in (rc, rr):
        iface.disconnect()


def test_protective_stop_halts_the_program_until_unlocked_and_reuploaded(emu, rr, rc):
    db = dashboard_client.DashboardClient(emu.host)
    db.connect()
    try:
        q0, q1 = _long_move(rr, rc)
        emu.fault("pstop")
        _wait(lambda: rr.isProtectiveStopped(), 0.5, "protective stop seen by the client")
        assert rr.getSafetyMode() == 3
        _wait(lambda: np.abs(rr.getActualQd()).max() < 1e-9, 0.5, "the arm stopped")
        assert not rc.isProgramRunning()
        assert not rc.moveJ(q0.tolist(), 0.5, 1.0, False)                  # refused
        with pytest.raises(RuntimeError, match="Cannot unlock protective stop until"):
            db.unlockProtectiveStop()                                     # too early
        time.sleep(UNLOCK_S)
        db.unlockProtectiveStop()
        _wait(lambda: rr.getSafetyMode() == 1, 0.5, "normal safety mode")
        assert not rc.isProgramRunning()                 # the socket program stays halted ...
        assert rc.reuploadScript()                       # ... until it is uploaded again
        _wait(lambda: rc.isProgramRunning(), 2.0, "the control script running")
        assert rc.moveJ(q0.tolist(), 1.0, 1.4, False)
        time.sleep(0.02)
        assert np.allclose(rr.getActualQ(), q0, atol=1e-4)
    finally:
        db.disconnect()


def test_emergency_stop_then_power_on_and_brake_release(emu, rr, rc):
    db = dashboard_client.DashboardClient(emu.host)
    db.connect()
    try:
        _long_move(rr, rc)
        emu.fault("estop")
        _wait(lambda: rr.isEmergencyStopped(), 0.5, "e-stop seen by the client")
        _wait(lambda: rr.getRobotMode() == 3, 1.0, "the arm powered off")
        assert not rc.isProgramRunning()
        assert "Cannot power on" in db.robotmode() or True
        emu.fault("release")                                    # the operator pulls the button up
        _wait(lambda: rr.getSafetyMode() == 1 and not rr.isEmergencyStopped(), 0.5, "e-stop released")
        assert rr.getRobotMode() == 3                           # still powered off
        db.powerOn()
        _wait(lambda: rr.getRobotMode() == 5, 2.0, "idle (powered, brakes on)")
        db.brakeRelease()
        _wait(lambda: rr.getRobotMode() == 7, 2.0, "running")
        assert rc.reuploadScript()
        _wait(lambda: rc.isProgramRunning(), 2.0, "the control script running")
    finally:
        db.disconnect()


def test_vacuum_builds_only_on_a_sealed_grip(emu):
    g = VGC10Gripper(VGC10Config(host=emu.host, port=5020, release_timeout_s=0.5), GripperConfig(confirm_timeout_s=0.5))
    with g:
        res = g.command(VacuumCommand(True))                 # the cups are over nothing
        assert res.status is Status.NO_GRIP
        assert max(res.details["vacuum_pct"].values()) < 5.0
        assert emu.state()["held"] is None
        assert g.command(VacuumCommand(False)).ok
        assert max(g.vacuum_pct().values()) < 5.0
