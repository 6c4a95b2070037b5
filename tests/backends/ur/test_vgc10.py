"""VGC10Gripper against a real Modbus TCP server on loopback (pymodbus) holding the
Compute Box's VGC10 registers, with simulated seals."""
from __future__ import annotations

import time

import pytest

from remp_robot.backends.commands import Status, VacuumCommand
from remp_robot.backends.interfaces import BackendError, NotConnectedError
from remp_robot.backends.ur.vgc10 import (MODE_GRIP, MODE_IDLE, MODE_RELEASE, VGC10Gripper,
                                          control_word)
from remp_robot.config import GripperConfig, VGC10Config
from tests.backends.ur.test_support import VGC10Server, free_port


@pytest.fixture
def server():
    with VGC10Server() as srv:
        yield srv


def gripper_for(srv, confirm_timeout_s: float = 1.0, **kw) -> VGC10Gripper:
    """The gripper from its config sections, as the cell makes it.  Each Modbus request
    may take 2 s (the production 0.3 s, meant for a Compute Box on a cable, is a flaky
    bound for a Python server thread on a busy 2-core test machine)."""
    kw.setdefault("timeout_s", 2.0)
    return VGC10Gripper(VGC10Config(host="127.0.0.1", port=srv.port, **kw), GripperConfig(confirm_timeout_s=confirm_timeout_s))


def test_control_word_matches_the_connectivity_guide():
    assert control_word(MODE_GRIP, 75) == 0x014B == 331      # the guide's example
    assert control_word(MODE_IDLE, 60) == 0x0200 == 512
    assert control_word(MODE_RELEASE, 60) == 0x0000


def test_grip_is_confirmed_from_the_measured_vacuum(server):
    with gripper_for(server) as g:
        res = g.command(VacuumCommand(True, ("A", "B"), vacuum_pct=60))
        assert res.status is Status.OK, res.message
        assert (0, 0x013C) in server.writes and (1, 0x013C) in server.writes
        assert res.details["vacuum_pct"] == {"A": 60.0, "B": 60.0}   # 600 per mille -> 60 %
        assert g.holding() and g.grip_watch() is None


def test_no_seal_is_no_grip_with_the_open_cup_named(server):
    server.sealed["B"] = False
    with gripper_for(server, confirm_timeout_s=0.3) as g:
        t0 = time.monotonic()
        res = g.command(VacuumCommand(True, vacuum_pct=60))
        assert 0.25 <= time.monotonic() - t0 < 3.0
        assert res.status is Status.NO_GRIP
        assert "vacuum A 60.0 %, B 1.0 % after 0.3 s (needs 40 %): cup(s) B do not seal" in res.message
        assert not g.holding()


def test_dropping_vacuum_is_grip_lost(server):
    with gripper_for(server) as g:
        assert g.command(VacuumCommand(True, vacuum_pct=50)).ok
        server.sealed["A"] = False
        assert not g.holding()
        assert g.grip_watch() is Status.GRIP_LOST


def test_release_writes_release_and_waits_for_the_vacuum_to_fall(server):
    with gripper_for(server) as g:
        assert g.command(VacuumCommand(True, vacuum_pct=60)).ok
        res = g.command(VacuumCommand(False))
        assert res.ok, res.message
        assert server.command_words() == (0x0000, 0x0000)
        assert g.vacuum_pct() == {"A": 0.0, "B": 0.0}
        assert not g.holding()


def test_target_above_80_percent_is_clipped_and_reported(server):
    with gripper_for(server) as g:
        res = g.command(VacuumCommand(True, vacuum_pct=95))
        assert res.details["target_pct_sent"] == 80
        assert server.command_words() == (0x0150, 0x0150)


def test_unknown_channel_is_refused_without_writing(server):
    with gripper_for(server) as g:
        n = len(server.writes)
        res = g.command(VacuumCommand(True, ("A", "C")))
        assert res.status is Status.NO_GRIP and "unknown vacuum channel(s) ['C']" in res.message
        assert len(server.writes) == n


def test_nothing_listening_is_a_quick_backend_error():
    g = VGC10Gripper(VGC10Config(host="127.0.0.1", port=free_port(), timeout_s=0.5))
    t0 = time.monotonic()
    with pytest.raises(BackendError, match=r"OnRobot Compute Box at 127.0.0.1:\d+ \(unit 65\): no Modbus TCP connection"):
        g.connect()
    assert time.monotonic() - t0 < 5.0
    assert not g.is_connected


def test_wrong_unit_id_is_a_clear_backend_error(server):
    g = gripper_for(server, unit_id=66)
    with pytest.raises(BackendError, match=r"unit 66\): reading register 258 failed: Modbus exception .*unit id 66\?"):
        g.connect()
    assert not g.is_connected


def test_unconnected_use_raises():
    with pytest.raises(NotConnectedError, match="VGC10Gripper is not connected"):
        VGC10Gripper().holding()


def test_settings_validate_in_the_config():
    from remp_robot.config import load_config
    from remp_robot.errors import ConfigError

    with pytest.raises(ConfigError, match="gripper.confirm_pct"):
        load_config(None, ["gripper.confirm_pct=90"])
    with pytest.raises(ConfigError, match="vgc10.port"):
        load_config(None, ["vgc10.port=70000"])


def test_a_dead_compute_box_during_a_hold_raises_a_clear_error():
    srv = VGC10Server().__enter__()
    g = gripper_for(srv)
    g.connect()
    assert g.command(VacuumCommand(True)).ok
    srv.__exit__(None, None, None)  # the Compute Box goes away
    t0 = time.monotonic()
    with pytest.raises(BackendError, match=r"OnRobot Compute Box at 127.0.0.1:\d+ \(unit 65\): reading register 258 failed"):
        g.holding()
    assert time.monotonic() - t0 < 5.0
    g.disconnect()
