"""ur-rtde hosted in a child process: every call bounded, the child always ended.

Against the real ur-rtde 1.6.5: its receive constructor hangs, holding the GIL, on a
listener that accepts and never answers; hosted, that is a ``RuntimeError`` after the bound and a killed child, and this process
goes on.  A child that crashes is a ``RuntimeError`` naming the signal."""
from __future__ import annotations

import os
import signal
import socket
import threading
from pathlib import Path

import pytest

pytest.importorskip("rtde_receive")

from remp_robot.backends.ur.rtde_host import CHILD, HostedInterface  # noqa: E402
from tests.backends.ur.test_support import loopback_ip  # noqa: E402


def hosted_children() -> list[int]:
    """The pids of this process's live rtde_child processes."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[1]) == os.getpid() and fields[0] != "Z" and str(CHILD).encode() in cmd:
            out.append(int(d.name))
    return out


@pytest.fixture
def silent_listener():
    """``(ip, 30004)`` accepting (kernel backlog) and never answering."""
    ip = loopback_ip()
    lst = socket.socket()
    lst.bind((ip, 30004))
    lst.listen(4)
    yield ip
    lst.close()


def test_a_refused_connection_comes_back_as_the_same_runtime_error():
    with pytest.raises(RuntimeError, match="Could not connect to: .* at 30004"):
        HostedInterface("receive", loopback_ip(), start_timeout_s=10)
    assert hosted_children() == []


def test_a_constructor_that_hangs_is_bounded_and_its_process_killed(silent_listener):
    with pytest.raises(RuntimeError, match="connecting did not answer within 1 s"):
        HostedInterface("receive", silent_listener, start_timeout_s=1.0)
    assert hosted_children() == []


def test_a_child_that_crashes_is_a_runtime_error_naming_the_signal(silent_listener):
    crashed = threading.Event()

    def crash_it():   # as a crash inside ur-rtde would end it
        while not crashed.is_set():
            for pid in hosted_children():
                os.kill(pid, signal.SIGSEGV)
                crashed.set()
            crashed.wait(0.05)

    t = threading.Thread(target=crash_it, daemon=True)
    t.start()
    try:
        with pytest.raises(RuntimeError, match=r"its process ended \(signal 11\)"):
            HostedInterface("receive", silent_listener, start_timeout_s=60.0)
    finally:
        crashed.set()
        t.join(5)
    assert hosted_children() == []
