"""URRobot: connection guards against real sockets (and the real ur_rtde), moves against
fake driver interfaces at the ur_rtde boundary, the gripper on a real Modbus server."""
from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import time

import pytest

from remp_robot.backends.commands import MoveJoints, MoveLinear, Status, VacuumCommand
from remp_robot.backends.interfaces import BackendError, NotConnectedError
from remp_robot.backends.ur.arm import URRobot
from remp_robot.backends.ur.vgc10 import VGC10Gripper
from remp_robot.config import GripperConfig, URConfig, VGC10Config
from remp_robot.errors import ConfigError
from tests.backends.ur.test_support import FakeControl, FakeController, FakeFactory, RTDEPeer, VGC10Server, loopback_ip

PUSH = MoveLinear(((0.45, -0.1, 0.05, 0.0, 3.14159, 0.0), (0.50, -0.05, 0.05, 0.0, 3.14159, 0.0)),
                  speed_m_s=0.05, accel_m_s2=0.5, blend_m=0.005)


def ur(host: str, tcp_length_m: float = 0.16, **kw) -> URRobot:
    """The arm from its config section, as the cell makes it (plus test-only driver options)."""
    opts = {k: kw.pop(k) for k in ("factory", "preflight") if k in kw}
    return URRobot(URConfig(host=host, **kw), tcp_length_m=tcp_length_m, **opts)


def fake_robot(ctrl: FakeController, **kw) -> URRobot:
    return ur("10.0.0.2", preflight=False, factory=FakeFactory(ctrl), **kw)


def test_the_arm_needs_an_address():
    with pytest.raises(ConfigError, match="robot's address"):
        URRobot(URConfig(), tcp_length_m=0.16)


# --- connecting -------------------------------------------------------------------------------
def test_connection_refused_is_a_quick_backend_error():
    ip = loopback_ip()  # nothing listens on it
    robot = ur(ip, timeout_s=0.5)
    t0 = time.monotonic()
    with pytest.raises(BackendError, match=r"nothing listens on the RTDE port 30004 \(connection refused\)") as e:
        robot.connect()
    assert time.monotonic() - t0 < 3.0
    assert ip in str(e.value)
    assert not robot.is_connected


def test_real_ur_rtde_refusal_becomes_a_backend_error():
    """Without the pre-flight, the real ur_rtde constructor's RuntimeError is wrapped."""
    robot = ur(loopback_ip(), timeout_s=0.5, preflight=False)
    with pytest.raises(BackendError, match="the RTDE receive interface could not connect: .*Could not connect"):
        robot.connect()


def test_connection_hang_is_a_backend_error_after_the_timeout():
    """A listener that accepts (kernel backlog) and never answers.  Run in a child process:
    if the guard failed, ur_rtde would hang holding the GIL and only a kill ends it."""
    ip = loopback_ip()
    srv = socket.socket()
    srv.bind((ip, 30004))
    srv.listen(8)
    try:
        code = textwrap.dedent(f"""
            import time
            from remp_robot.backends.interfaces import BackendError
            from remp_robot.backends.ur.arm import URRobot
            from remp_robot.config import URConfig
            t0 = time.monotonic()
            try:
                URRobot(URConfig(host={ip!r}, timeout_s=0.5), tcp_length_m=0.16).connect()
            except BackendError as e:
                print("ERR", round(time.monotonic() - t0, 2), e)
            else:
                print("CONNECTED")
        """)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    finally:
        srv.close()
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("ERR"), line
    assert f"robot at {ip} did not answer the RTDE handshake within 0.5 s: is Remote Control mode on" in line
    elapsed = float(line.split()[1])
    assert 0.4 <= elapsed < 10.0


def test_silent_dashboard_is_a_backend_error():
    ip = loopback_ip()
    with RTDEPeer(ip, remote=None):
        with pytest.raises(BackendError, match=r"dashboard server \(port 29999\) did not answer within 0.5 s"):
            ur(ip, timeout_s=0.5).connect()


def test_local_mode_is_refused_before_the_driver_is_called():
    ip = loopback_ip()
    factory = FakeFactory(FakeController())
    with RTDEPeer(ip, remote="false"):
        with pytest.raises(BackendError, match="is in Local mode: switch it to Remote Control"):
            ur(ip, timeout_s=0.5, factory=factory).connect()
    assert factory.made == []


def test_preflight_passes_then_the_driver_connects_and_sets_the_tool():
    ip = loopback_ip()
    ctrl = FakeController()
    with RTDEPeer(ip, remote="true"):
        robot = ur(ip, timeout_s=0.5, tcp_length_m=0.17, payload_kg=0.8, factory=FakeFactory(ctrl))
        robot.connect()
    assert robot.is_connected
    assert ("setTcp", [0.0, 0.0, 0.17, 0.0, 0.0, 0.0]) in ctrl.calls
    assert ("setPayload", 0.8, [0.0, 0.0, 0.05]) in ctrl.calls


def test_unconnected_use_raises():
    robot = ur("10.0.0.2")
    with pytest.raises(NotConnectedError, match="URRobot is not connected"):
        robot.state()
    with pytest.raises(NotConnectedError):
        robot.move_linear(PUSH)


# --- moves ------------------------------------------------------------------------------------
def test_move_linear_sends_the_path_and_ends_ok():
    ctrl = FakeController(move_s=0.1)
    with fake_robot(ctrl) as robot:
        res = robot.move_linear(PUSH)
        assert res.status is Status.OK, res.message
        moves = [c for c in ctrl.calls if c[0] == "moveL"]
        assert len(moves) == 1
        path, asynchronous = moves[0][1], moves[0][2]
        assert asynchronous is True
        assert path[0] == [0.45, -0.1, 0.05, 0.0, 3.14159, 0.0, 0.05, 0.5, 0.005]
        assert path[1][6:] == [0.05, 0.5, 0.0]  # no blend on the last waypoint
        assert not any(c[0] == "stopL" for c in ctrl.calls)
        st = robot.state()
        assert st.mode == "running" and list(st.tcp_pose_in_base) == list(PUSH.poses[-1])


def test_move_joints_ends_ok():
    ctrl = FakeController(move_s=0.05)
    with fake_robot(ctrl) as robot:
        res = robot.move_joints(MoveJoints((0.1,) * 6, speed_rad_s=0.5, accel_rad_s2=1.0))
        assert res.ok, res.message
        assert ("moveJ", [0.1] * 6, 0.5, 1.0, True) in ctrl.calls


@pytest.fixture
def vgc10():
    with VGC10Server() as srv:
        # 2 s a Modbus request: the server is a Python thread on a possibly busy test machine
        g = VGC10Gripper(VGC10Config(host="127.0.0.1", port=srv.port, timeout_s=2.0), GripperConfig(confirm_timeout_s=1.0))
        g.connect()
        yield srv, g
        g.disconnect()


def test_protective_stop_mid_push_stops_the_arm_and_keeps_the_vacuum(vgc10):
    srv, gripper = vgc10
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.1, lambda c: (setattr(c, "safety_mode", 3), setattr(c, "protective", True)))
    with fake_robot(ctrl) as robot:
        assert gripper.command(VacuumCommand(True, vacuum_pct=60)).ok
        t0 = time.monotonic()
        res = robot.move_linear(PUSH, gripper.grip_watch)
        assert time.monotonic() - t0 < 1.5  # stopped, not run to the end
    assert res.status is Status.PROTECTIVE_STOP
    assert "protective stop (safety mode 3)" in res.message
    assert "arm stopped, vacuum left on, still holding the object" in res.message   # the vacuum state, said
    assert any(c[0] == "stopL" for c in ctrl.calls)
    assert srv.command_words() == (0x013C, 0x013C)  # still gripping at 60 %: nothing released it
    assert gripper.holding()


def test_a_protective_stop_flag_ahead_of_its_safety_mode_is_named_as_the_flag_says():
    """The flag (safety_status_bits) and the safety mode are separate RTDE fields: one
    package may carry the new flag with the old mode; the message must not say 'normal'."""
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.1, lambda c: setattr(c, "protective", True))
    with fake_robot(ctrl) as robot:
        res = robot.move_linear(PUSH)
    assert res.status is Status.PROTECTIVE_STOP
    assert "protective stop: check for a collision" in res.message and "normal" not in res.message


def test_emergency_stop_mid_move(vgc10):
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.05, lambda c: (setattr(c, "safety_mode", 7), setattr(c, "emergency", True)))
    with fake_robot(ctrl) as robot:
        res = robot.move_linear(PUSH)
    assert res.status is Status.EMERGENCY_STOP
    assert "robot emergency stop (safety mode 7): release the e-stop" in res.message


def test_grip_loss_during_a_push_stops_the_arm(vgc10):
    srv, gripper = vgc10
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.1, lambda c: srv.sealed.update(B=False))  # cup B loses its seal mid-drag
    with fake_robot(ctrl) as robot:
        assert gripper.command(VacuumCommand(True, vacuum_pct=60)).ok
        res = robot.move_linear(PUSH, gripper.grip_watch)
    assert res.status is Status.GRIP_LOST
    assert "moveL stopped: grip lost; arm stopped" in res.message
    assert any(c[0] == "stopL" for c in ctrl.calls)
    assert srv.command_words() == (0x013C, 0x013C)  # the arm does not release
    assert gripper.vacuum_pct()["B"] < 5


def test_stop_request_during_a_move():
    ctrl = FakeController(move_s=2.0)
    with fake_robot(ctrl) as robot:
        ctrl.at(0.05, lambda c: robot.stop())
        res = robot.move_linear(PUSH)
    assert res.status is Status.STOPPED and "stopped on request" in res.message
    assert any(c[0] == "stopL" for c in ctrl.calls)


def test_lost_connection_then_read_only_state():
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.05, lambda c: (setattr(c, "control_connected", False), setattr(c, "receive_connected", False)))
    with fake_robot(ctrl) as robot:
        res = robot.move_linear(PUSH)
        assert res.status is Status.CONNECTION_LOST
        assert "connection was lost during the move" in res.message
        again = robot.move_linear(PUSH)
        assert again.status is Status.CONNECTION_LOST and "start the run again to reconnect" in again.message
        # both interfaces were dropped at the loss (hosted ones are killed: no ur-rtde reconnects)
        assert ("control.disconnect",) in ctrl.calls and ("receive.disconnect",) in ctrl.calls
        st = robot.state()  # a new receive interface, read-only
        assert robot.factory.made == ["receive", "control", "receive"]
        assert st.mode == "running" and len(st.q) == 6
        ctrl.receive_connected = False
        ctrl.reconnect_ok = False
        st = robot.state()
        assert st.mode == "disconnected"


def test_rtde_data_that_stop_coming_are_a_lost_link_and_no_stop_is_claimed():
    """A pulled cable: both connections still look up, but the data stop; after the link
    timeout the move ends as a lost link, no stop is sent (it could not arrive) and both
    interfaces are dropped (hosted ones killed, so ur-rtde's own reconnects never start)."""
    ctrl = FakeController(move_s=5.0)
    ctrl.at(0.05, lambda c: setattr(c, "frozen_ts", 123.0))
    with fake_robot(ctrl, watchdog_hz=5.0) as robot:
        robot.link_timeout_s = 0.3
        res = robot.move_linear(PUSH)
        assert res.status is Status.CONNECTION_LOST
        assert "no RTDE data for" in res.message and "no stop could be sent" in res.message
        assert "watchdog stops the arm 0.2 s after the last packet" in res.message
        assert "arm stopped," not in res.message
        assert not any(c[0] in ("stopL", "stopJ") for c in ctrl.calls)
        assert ("control.disconnect",) in ctrl.calls and ("receive.disconnect",) in ctrl.calls
        assert robot.move_linear(PUSH).status is Status.CONNECTION_LOST   # refused until connect()


def test_connect_after_a_lost_link_opens_both_interfaces_again():
    ctrl = FakeController(move_s=2.0)
    ctrl.at(0.05, lambda c: setattr(c, "control_connected", False))
    with fake_robot(ctrl) as robot:
        assert robot.move_linear(PUSH).status is Status.CONNECTION_LOST
        ctrl.control_connected = True
        robot.connect()
        assert robot.factory.made == ["receive", "control", "receive", "control"]
        assert robot.move_linear(PUSH).status is Status.OK


def test_a_move_is_not_sent_in_a_protective_stop():
    ctrl = FakeController()
    with fake_robot(ctrl) as robot:
        ctrl.safety_mode, ctrl.protective = 3, True
        res = robot.move_linear(PUSH)
        assert robot.state().mode == "protective_stop"
    assert res.status is Status.PROTECTIVE_STOP and "(the moveL was not sent)" in res.message
    assert not any(c[0] == "moveL" for c in ctrl.calls)


def test_connecting_in_a_protective_stop_says_what_to_do_and_uploads_nothing():
    ctrl = FakeController()
    ctrl.safety_mode, ctrl.protective = 3, True
    robot = fake_robot(ctrl, ready_timeout_s=0.1)
    with pytest.raises(BackendError, match="is in a protective stop.*unlock it on the pendant, then run the same "
                                          "command again"):
        robot.connect()
    assert not any(c[0] in ("setTcp", "moveL", "moveJ") for c in ctrl.calls)


def test_a_move_that_never_ends_times_out():
    ctrl = FakeController(move_s=60.0)
    with fake_robot(ctrl, move_timeout_margin_s=0.2) as robot:
        res = robot.move_linear(MoveLinear(((0.4, -0.1, 0.2, 0.0, 3.14159, 0.0),), speed_m_s=0.25))
    assert res.status is Status.TIMEOUT and "did not finish within" in res.message
    assert any(c[0] == "stopL" for c in ctrl.calls)


def test_a_grip_check_that_fails_stops_the_arm():
    ctrl = FakeController(move_s=2.0)

    def broken_watch():
        raise BackendError("OnRobot Compute Box at 192.168.1.1:502 (unit 65): reading register 258 failed: timeout")

    with fake_robot(ctrl) as robot:
        res = robot.move_linear(PUSH, broken_watch)
    assert res.status is Status.CONNECTION_LOST
    assert "reading register 258 failed: timeout; arm stopped (the grip could not be checked)" in res.message
    assert any(c[0] == "stopL" for c in ctrl.calls)


def test_a_timed_out_move_whose_stop_fails_claims_no_stop(monkeypatch):
    """The stop after a timeout could not be sent (the link died under it): the message says
    so, and never that the arm was stopped."""
    def dead_link(self, a=10.0, asynchronous=False):
        self.c.calls.append(("stopL", a))
        raise RuntimeError("RTDEControlInterface: Failed to send command, the connection is closed")

    monkeypatch.setattr(FakeControl, "stopL", dead_link)
    ctrl = FakeController(move_s=60.0)
    with fake_robot(ctrl, move_timeout_margin_s=0.2) as robot:
        res = robot.move_linear(MoveLinear(((0.4, -0.1, 0.2, 0.0, 3.14159, 0.0),), speed_m_s=0.25))
    assert res.status is Status.TIMEOUT and "did not finish within" in res.message
    assert any(c[0] == "stopL" for c in ctrl.calls)
    assert "arm stopped" not in res.message and "no stop could be sent" in res.message


def test_a_poll_after_the_link_was_lost_reads_as_not_connected():
    # the interfaces are ended (None) after a lost link; the move loop may poll once more
    from remp_robot.backends.ur.arm import _reads

    up, q = _reads(None, "isConnected", "getActualQ")
    assert up is False and isinstance(q, RuntimeError) and "link was lost" in str(q)
