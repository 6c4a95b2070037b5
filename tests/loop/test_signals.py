"""SIGTERM and SIGHUP end a run as Ctrl-C does: the arm stopped, the session closed."""
from __future__ import annotations

import os
import signal

import pytest

from remp_robot.backends.cell import Table
from remp_robot.config import Config
from remp_robot.loop.observe import run_on_cell
from remp_robot.loop.signals import Terminated, interrupt_on_signals, stopped_by


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_raises_a_keyboard_interrupt_in_the_main_thread_and_the_old_handler_comes_back(sig):
    before = signal.getsignal(sig)
    with pytest.raises(KeyboardInterrupt) as e:
        with interrupt_on_signals():
            os.kill(os.getpid(), sig)
    assert isinstance(e.value, Terminated) and stopped_by(e.value) == signal.Signals(sig).name
    assert signal.getsignal(sig) is before
    assert stopped_by(KeyboardInterrupt()) == "Ctrl-C"


class _Arm:
    def __init__(self):
        self.stops = 0

    def stop(self):
        self.stops += 1


class _Cell:
    """A cell whose camera look is where the operator's ``kill`` lands."""

    dry_run = False

    def __init__(self):
        self.robot, self.gripper, self.table = _Arm(), None, Table.from_config(Config())


class _Recorder:
    def __init__(self):
        self.closed = []

    def on_step(self, step):
        pass

    def close(self, result=None, *, error=None):
        self.closed.append((result, error))


def test_sigterm_during_a_run_stops_the_arm_and_closes_the_session(monkeypatch):
    import remp_robot.loop.observe as observe

    def look_killed(cell, cfg, survey=True):
        def look(k):
            os.kill(os.getpid(), signal.SIGTERM)
            raise AssertionError("the signal did not interrupt the look")
        return look

    monkeypatch.setattr(observe, "cell_look", look_killed)
    cell, rec = _Cell(), _Recorder()
    with pytest.raises(KeyboardInterrupt):
        run_on_cell(cell, Config(), goal_view=None, recorder=rec)
    assert cell.robot.stops == 1
    assert len(rec.closed) == 1 and isinstance(rec.closed[0][1], Terminated) and rec.closed[0][0] is None
