"""The emulated controller's RTDE watchdog, tick by tick on a given clock.

A real controller's real-time loop never stalls; the emulator's control thread can (a
loaded machine: gaps of 0.3-0.45 s were seen at load ~8), while the client's kicks wait
unread in the socket.  Beyond the physics' catch-up window (``stall_after_s``: the arm
moves that time too, so it counts) such a stall is the emulator's and must not stop a
client that kicked all along; a client that truly goes silent must still be stopped one
watchdog period (plus a tick) of the controller's running time after its last packet.
"""
from __future__ import annotations

from remp_robot.emulator.controller import CMD_WATCHDOG, Controller

TICK = 0.002                      # 500 Hz
CATCH_UP = 0.2                    # the cell's: 48 physics steps at 240 Hz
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
    c = Controller(_StandingArm(), (5, 15, 0, 0), stall_after_s=CATCH_UP)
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


def test_a_stall_of_the_control_thread_is_not_time_without_input():
    """Kicks every 0.125 s; the control thread stalls 0.6 s after a kick, and the two kicks
    sent meanwhile are applied only after the first tick past the stall (as the RTDE
    thread reads them then).  Before: that tick saw 1.07 s without input and stopped the
    program; now 0.4 s of the stall (beyond the catch-up window) is the emulator's."""
    c, t = _controller_with_watchdog(1.0)
    for _ in range(4):                       # kicked every 0.125 s
        t = _run(c, t, t + 0.125)
        c.apply_inputs({"input_int_register_0": 0}, t)
    last_kick = t
    t = _run(c, t, t + 0.47)                 # running normally ...
    t += 0.6                                 # ... then the emulator's own stall
    c.tick(t)
    assert c.program_running, c.log[-1]
    c.apply_inputs({"input_int_register_0": 0}, t)   # the kicks that waited in the socket
    t = _run(c, t, t + 0.5)
    assert c.program_running
    assert t - last_kick > 1.0               # more than a period since the kick before the stall


def test_after_a_stall_a_silent_client_is_still_stopped():
    c, t0 = _controller_with_watchdog(1.0)
    t = _run(c, t0, t0 + 0.3)
    t += 0.5                                 # a stall: 0.3 s of it beyond the catch-up window
    c.tick(t)
    lost = 0.5 - CATCH_UP
    t = _run(c, t, t0 + lost + 0.99)         # 0.99 s of running time since the last packet
    assert c.program_running
    _run(c, t, t0 + lost + 1.0 + 2 * TICK)
    assert not c.program_running


def test_a_gap_within_the_catch_up_window_counts():
    """The arm moves through a 0.15 s gap (the physics catches up): so does the watchdog."""
    c, t0 = _controller_with_watchdog(1.0)
    t = _run(c, t0, t0 + 0.9)
    c.tick(t + 0.15)
    assert not c.program_running
