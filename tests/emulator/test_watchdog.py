"""The emulated controller's RTDE watchdog, tick by tick on a given clock.

A real controller's real-time loop never stalls; the emulator's threads can (a loaded
machine: control-tick gaps of 0.3-0.45 s were seen at load ~8), and then a kick that has
arrived waits unread in the socket, or read, for the world's lock.  The watchdog is
measured against the packages' arrival: such a kick is not a missing kick; a client that
truly goes silent is still stopped one watchdog period (plus a tick) after its last packet.
"""
from __future__ import annotations

from remp_robot.emulator.controller import CMD_WATCHDOG, Controller

TICK = 0.002                      # 500 Hz
SCRIPT = "def rtde_control():\n def rtde_cmd():\n  return 0\n end\n signal_ready()\nend\n"


class _StandingArm:
    motion = None
    moving = False

    def stop(self, decel: float, why: str) -> None:
        pass

    def halt(self) -> None:
        pass


def _controller_with_watchdog(hz: float) -> tuple[Controller, float]:
    """A playing control script with its watchdog set at ``t``; returns (controller, t)."""
    c = Controller(_StandingArm(), (5, 15, 0, 0))
    t = 100.0
    c.upload(SCRIPT, t)
    for _ in range(20):
        t += TICK
        c.tick(t)
    assert c.program_running
    c.regs.in_double[0] = hz
    c.apply_inputs({"input_int_register_0": CMD_WATCHDOG}, t)
    t += TICK
    c.tick(t)
    assert c.program.watchdog_hz == hz
    c.apply_inputs({"input_int_register_0": 0}, t)      # ur-rtde's clear command
    return c, t


def _run(c: Controller, t: float, until: float) -> float:
    while t + TICK <= until + 1e-9:
        t += TICK
        c.tick(t)
    return t


def test_a_silent_client_is_stopped_one_period_after_its_last_packet():
    c, t0 = _controller_with_watchdog(1.0)
    t = _run(c, t0, t0 + 0.99)
    assert c.program_running
    _run(c, t, t0 + 1.0 + 2 * TICK)
    assert not c.program_running
    assert "RTDE watchdog" in c.log[-1]


def test_a_kick_read_while_the_world_is_locked_counts_when_it_was_read():
    """The RTDE thread read a kick (stamped its arrival) and waits for the lock that the
    control thread holds (a grip stepping the world ahead); the control thread ticks first.
    Before: the tick saw 1.07 s without input and stopped the program."""
    c, t = _controller_with_watchdog(1.0)
    t = _run(c, t, t + 0.9)
    c.input_arrived(t)                       # read off the socket, not applied yet
    t = _run(c, t, t + 0.17)                 # the control thread goes on ticking
    assert c.program_running, c.log[-1]
    c.apply_inputs({"input_int_register_0": 0}, t)
    t = _run(c, t, t + 0.99)
    assert c.program_running


def test_a_silent_client_is_stopped_on_time_across_a_stall_of_the_control_thread():
    c, t0 = _controller_with_watchdog(1.0)
    t = _run(c, t0, t0 + 0.3)
    t += 0.5                                 # the control thread stalls; nothing arrives meanwhile
    c.tick(t)
    t = _run(c, t, t0 + 0.99)
    assert c.program_running
    _run(c, t, t0 + 1.0 + 2 * TICK)
    assert not c.program_running


def test_a_kick_that_arrived_but_waits_unread_is_not_a_missing_kick():
    """The control thread ticks while the RTDE thread has not yet read a kick that arrived:
    for the controller the kick is there (the input arrived); once it is applied, on."""
    c, t = _controller_with_watchdog(1.0)
    waiting = [False]
    c.input_pending = lambda: waiting[0]
    t = _run(c, t, t + 0.99)
    waiting[0] = True                        # the client's kick is in the socket, unread
    t = _run(c, t, t + 0.1)
    assert c.program_running
    c.apply_inputs({"input_int_register_0": 0}, t)
    waiting[0] = False
    t = _run(c, t, t + 0.99)
    assert c.program_running
    _run(c, t, t + 0.02)                     # and then nothing: stopped
    assert not c.program_running


def test_the_rtde_server_says_when_a_watchdog_input_waits_unread_but_never_in_a_silence():
    import socket
    import threading

    from remp_robot.emulator.servers import Links, RTDEServer

    links = Links()
    server = RTDEServer(None, links, threading.Event(), 500.0, dict)
    ours, client = socket.socketpair()
    try:
        server._watched.add(ours)
        assert not server.input_pending()
        client.sendall(b"\x00\x04U\x01")      # a data package arrived, not read yet
        assert server.input_pending()
        links.silent_until = float("inf")     # a pulled cable: nothing that was sent arrives
        assert not server.input_pending()
    finally:
        ours.close()
        client.close()
