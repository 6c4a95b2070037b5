"""The emulator as a test peer: ``remp-robot emulate serve`` in a subprocess on its own
loopback address, always ended by the fixture's finalizer (and by PR_SET_PDEATHSIG if
the test process dies)."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from pathlib import Path

from remp_robot.emulator.cell import ask

# ``remp-robot`` through the interpreter of the tests (verbs and emulate registered)
CLI = [sys.executable, "-c", "import remp_robot.cli.verbs, remp_robot.cli.emulate_cmd; "
                             "from remp_robot.cli.main import main; main()"]
_counter = itertools.count(5)


def fresh_host() -> str:
    """127.0.<pid-based>.<n>: distinct per test and per parallel test run, never 127.0.0.1."""
    return f"127.{20 + os.getpid() % 200}.{os.getpid() // 200 % 250 + 1}.{next(_counter) % 250 + 2}"


class Emulator:
    def __init__(self, scene: Path, tmp: Path, state: str = "start", args: tuple[str, ...] = (),
                 host: str | None = None):
        self.host = host or fresh_host()
        self.config = tmp / f"emu-{self.host}.yaml"
        self.log = tmp / f"emu-{self.host}.log"
        self.cmd = CLI + ["emulate", "serve", "--host", self.host, "--scene", str(scene), "--state", state,
                          "--config-out", str(self.config), *args]
        self.proc: subprocess.Popen | None = None

    def start(self, timeout_s: float = 60.0) -> "Emulator":
        self._out = open(self.log, "wb")
        self.proc = subprocess.Popen(self.cmd, stdout=self._out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout_s
        while not self.config.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"emulator exited {self.proc.returncode}: {self.log.read_text()[-2000:]}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"emulator not listening within {timeout_s} s: {self.log.read_text()[-2000:]}")
            time.sleep(0.05)
        return self

    def state(self) -> dict:
        ans = ask(self.host, {"op": "state"})
        assert ans["ok"], ans
        return ans["state"]

    def fault(self, kind: str, seconds: float | None = None) -> str:
        ans = ask(self.host, {"op": "fault", "kind": kind, "seconds": seconds})
        assert ans["ok"], ans
        return ans["message"]

    def wait_for(self, pred, timeout_s: float, what: str, period_s: float = 0.02) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.state()
            if pred(st):
                return st
            if time.monotonic() > deadline:
                raise AssertionError(f"{what} not within {timeout_s} s; last state {st}")
            time.sleep(period_s)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if getattr(self, "_out", None):
            self._out.close()
