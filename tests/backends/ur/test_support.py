"""Test peers for the lab-cell backends (no tests here; imported by tests/test_ur_*.py).

* :class:`VGC10Server`: a real Modbus TCP server (pymodbus) on loopback holding the
  Compute Box's VGC10 registers, with a little physics: a channel commanded to grip
  reads the target vacuum (per mille) while ``sealed`` is set, ~1 % otherwise.
* :class:`FakeController` with :class:`FakeReceive` / :class:`FakeControl`: stand-ins
  for ur_rtde's ``RTDEReceiveInterface`` / ``RTDEControlInterface`` at the driver
  boundary (same method names), whose moves take wall-clock time and whose safety mode,
  robot mode and links can be flipped by timed events during a move.
* :func:`rtde_peer`: a socket server on ``(ip, 30004)`` that answers the RTDE
  protocol-version request, with an optional dashboard on 29999.
"""
from __future__ import annotations

import asyncio
import random
import socket
import struct
import threading
import time

from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice


def free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def loopback_ip() -> str:
    """A random 127.x.y.z address, so a fixed port (30004) is free on it."""
    return f"127.{random.randint(20, 250)}.{random.randint(1, 250)}.{random.randint(2, 250)}"


class VGC10Server:
    """The Compute Box's VGC10 (unit 65) on ``127.0.0.1:port``, registers 0-299."""

    def __init__(self, unit_id: int = 65, leak_per_mille: int = 10):
        self.unit_id = unit_id
        self.port = free_port()
        self.sealed = {"A": True, "B": True}
        self.leak = leak_per_mille
        self.writes: list[tuple[int, int]] = []
        self.regs: list[int] | None = None
        self._loop = asyncio.new_event_loop()
        self._server = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    async def _action(self, fc, start, address, count, regs, values):
        self.regs = regs
        if values:
            for i, v in enumerate(values):
                self.writes.append((address + i, int(v)))
        self.update(regs)
        return None

    def update(self, regs=None) -> None:
        """The physics: actual vacuum (258, 259) from the commands (0, 1) and the seals."""
        regs = regs if regs is not None else self.regs
        if regs is None:
            return
        for ch, cmd_reg, vac_reg in (("A", 0, 258), ("B", 1, 259)):
            mode, target = regs[cmd_reg] >> 8, regs[cmd_reg] & 0xFF
            if mode == 0x01:
                regs[vac_reg] = target * 10 if self.sealed[ch] else self.leak
            else:
                regs[vac_reg] = 0

    def command_words(self) -> tuple[int, int]:
        return self.regs[0], self.regs[1]

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)

        async def main():
            dev = SimDevice(self.unit_id, simdata=[SimData(0, count=300, values=0, datatype=DataType.REGISTERS)],
                            action=self._action)
            self._server = ModbusTcpServer(dev, address=("127.0.0.1", self.port))
            await self._server.serve_forever()

        self._loop.run_until_complete(main())

    def __enter__(self):
        self._thread.start()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return self
            except OSError:
                time.sleep(0.02)
        raise RuntimeError("the test Modbus server did not start")

    def __exit__(self, *exc):
        if self._server is not None:
            asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop).result(5)
        self._thread.join(5)


class FakeController:
    """A UR controller as seen through ur_rtde: a move lasts ``move_s`` of wall time."""

    def __init__(self, move_s: float = 0.4):
        self.move_s = move_s
        self.safety_mode = 1
        self.robot_mode = 7
        self.protective = False
        self.emergency = False
        self.receive_connected = True
        self.control_connected = True
        self.q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
        self.tcp = [0.4, -0.1, 0.2, 0.0, 3.14159, 0.0]
        self.calls: list[tuple] = []
        self.events: list[tuple[float, object]] = []   # (seconds after a move starts, fn(ctrl))
        self._move_t0: float | None = None
        self._target = None
        self._idle_progress = -1
        self.reconnect_ok = True
        self.frozen_ts: float | None = None   # set: the RTDE data stop coming (a pulled cable), links look up

    def at(self, t_s: float, fn) -> None:
        self.events.append((t_s, fn))

    def tick(self) -> None:
        if self._move_t0 is None:
            return
        dt = time.monotonic() - self._move_t0
        for ev in list(self.events):
            if dt >= ev[0]:
                self.events.remove(ev)
                ev[1](self)
        if self.safety_mode != 1 or self.protective or self.emergency:
            self._halt()          # the controller stops by itself
        elif dt >= self.move_s:
            self.tcp = list(self._target) if self._target is not None else self.tcp
            self._halt()

    def _halt(self) -> None:
        if self._move_t0 is not None:
            self._move_t0 = None
            self._idle_progress = -2 if self._idle_progress == -1 else -1

    def start_move(self, target) -> None:
        self._move_t0 = time.monotonic()
        self._target = target

    @property
    def moving(self) -> bool:
        self.tick()
        return self._move_t0 is not None


class FakeReceive:
    def __init__(self, ctrl: FakeController):
        self.c = ctrl

    def _get(self, name, value):
        self.c.tick()
        if not self.c.receive_connected:
            raise RuntimeError(f"{name}: not connected")
        return value() if callable(value) else value

    def isConnected(self):
        self.c.tick()
        return self.c.receive_connected

    def reconnect(self):
        self.c.calls.append(("receive.reconnect",))
        self.c.receive_connected = self.c.reconnect_ok
        return self.c.reconnect_ok

    def disconnect(self):
        self.c.calls.append(("receive.disconnect",))

    def getActualQ(self):
        return self._get("getActualQ", lambda: list(self.c.q))

    def getActualQd(self):
        return self._get("getActualQd", lambda: [0.1 if self.c.moving else 0.0] * 6)

    def getActualTCPPose(self):
        return self._get("getActualTCPPose", lambda: list(self.c.tcp))

    def getTimestamp(self):
        return self._get("getTimestamp", lambda: time.monotonic() if self.c.frozen_ts is None else self.c.frozen_ts)

    def getSafetyMode(self):
        return self._get("getSafetyMode", lambda: self.c.safety_mode)

    def getRobotMode(self):
        return self._get("getRobotMode", lambda: self.c.robot_mode)

    def isProtectiveStopped(self):
        return self._get("isProtectiveStopped", lambda: self.c.protective)

    def isEmergencyStopped(self):
        return self._get("isEmergencyStopped", lambda: self.c.emergency)


class FakeControl:
    def __init__(self, ctrl: FakeController):
        self.c = ctrl

    def isConnected(self):
        self.c.tick()
        return self.c.control_connected

    def disconnect(self):
        self.c.calls.append(("control.disconnect",))

    def stopScript(self):
        self.c.calls.append(("stopScript",))

    def setTcp(self, pose):
        self.c.calls.append(("setTcp", list(pose)))
        return True

    def setPayload(self, kg, cog):
        self.c.calls.append(("setPayload", kg, list(cog)))
        return True

    def moveL(self, path, asynchronous=False):
        self.c.calls.append(("moveL", [list(p) for p in path], asynchronous))
        self.c.start_move(path[-1][:6])
        return True

    def moveJ(self, q, speed, accel, asynchronous=False):
        self.c.calls.append(("moveJ", list(q), speed, accel, asynchronous))
        self.c.start_move(None)
        return True

    def stopL(self, a=10.0, asynchronous=False):
        self.c.calls.append(("stopL", a))
        self.c._halt()

    def stopJ(self, a=2.0, asynchronous=False):
        self.c.calls.append(("stopJ", a))
        self.c._halt()

    def setWatchdog(self, hz):
        self.c.calls.append(("setWatchdog", hz))
        return True

    def kickWatchdog(self):
        return True

    def isProgramRunning(self):
        return True

    def getAsyncOperationProgress(self):
        return 0 if self.c.moving else self.c._idle_progress


class FakeFactory:
    def __init__(self, ctrl: FakeController):
        self.ctrl = ctrl
        self.made: list[str] = []

    def receive(self, host):
        """A new receive interface; after the first, one that connects only if ``reconnect_ok``."""
        again = "receive" in self.made
        self.made.append("receive")
        if again:
            if not self.ctrl.reconnect_ok:
                raise RuntimeError("Error: Could not connect to: 10.0.0.2 at 30004, verify the IP")
            self.ctrl.receive_connected = True
        return FakeReceive(self.ctrl)

    def control(self, host):
        self.made.append("control")
        return FakeControl(self.ctrl)


class RTDEPeer:
    """Answers the RTDE protocol-version request on ``(ip, 30004)``; optionally a
    dashboard on ``(ip, 29999)`` that greets and answers ``is in remote control``
    with ``remote`` ("true"/"false"), or accepts and stays silent (``remote=None``)."""

    def __init__(self, ip: str, remote: str | None = "true"):
        self.ip = ip
        self.remote = remote
        self._socks = []
        self._stop = threading.Event()

    def _serve(self, sock, handler):
        sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                conn, _ = sock.accept()
            except (socket.timeout, OSError):
                continue
            threading.Thread(target=handler, args=(conn,), daemon=True).start()

    def _rtde(self, conn):
        with conn:
            conn.settimeout(2)
            try:
                conn.recv(5)
                conn.sendall(struct.pack(">HBB", 4, 86, 1))
            except OSError:
                pass

    def _dashboard(self, conn):
        with conn:
            if self.remote is None:
                self._stop.wait(5)
                return
            conn.settimeout(2)
            try:
                conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
                f = conn.makefile("rb")
                f.readline()
                conn.sendall(self.remote.encode() + b"\n")
            except OSError:
                pass

    def __enter__(self):
        for port, handler in ((30004, self._rtde), (29999, self._dashboard)):
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.ip, port))
            s.listen()
            self._socks.append(s)
            threading.Thread(target=self._serve, args=(s, handler), daemon=True).start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        time.sleep(0.15)
        for s in self._socks:
            s.close()
