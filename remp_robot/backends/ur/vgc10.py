"""The OnRobot VGC10 two-channel vacuum gripper over Modbus TCP (the OnRobot Compute Box).

The Compute Box (default address 192.168.1.1, Modbus TCP port 502) forwards Modbus
requests to the tool; the VG10/VGC10 answers as unit (device) id **65** (0x41).
Register map, from OnRobot's *Connectivity Guide* (Modbus TCP section, "VG10 / VGC10"
register table); all registers are holding registers, written with function code 6
(or 16), read with function code 3:

======= ======== ============================ ===== =================================
address hex      register                     access value
======= ======== ============================ ===== =================================
0       0x0000   channel A control            R/W   high byte: mode (0x00 release,
                                                     0x01 grip, 0x02 idle); low byte:
                                                     target vacuum in % (grip only,
                                                     0-80).  e.g. 0x014B = grip at 75 %
1       0x0001   channel B control            R/W   as channel A
2       0x0002   current limit                R/W   mA (default 500, never > 1000)
258     0x0102   channel A actual vacuum      R     **1/1000 of relative vacuum**
                                                     (0-1000; 600 = 60 %)
259     0x0103   channel B actual vacuum      R     as channel A
======= ======== ============================ ===== =================================

The actual vacuum is in per mille, not in % like the set point ("extra accuracy is
desirable on the actual vacuum", the guide says); ``vacuum_scale_pct`` (0.1) converts.
Every address, the unit id and the scale are settings (:class:`VGC10Registers`,
:class:`~remp_robot.config.VGC10Config`), in case a Compute Box firmware maps the tool elsewhere.

These are protocol addresses (the number sent on the wire).  pymodbus's old
``ModbusSequentialDataBlock`` stores register ``n`` at block address ``n + 1``; the
client side here is not affected, and the test server uses ``SimData`` which takes
protocol addresses directly.

A grip is confirmed from the measured vacuum: every gripping channel at or above
``confirm_pct`` within ``confirm_timeout_s``, else ``Status.NO_GRIP`` (the pump is left
running: the executor decides whether to release).  :meth:`holding` reads the vacuum
again, so the inherited :meth:`Gripper.grip_watch` reports ``GRIP_LOST`` during a move
the moment a channel drops below ``hold_pct``.  A Modbus failure while reading raises
:class:`BackendError` (the arm then stops the move: it does not guess).
"""
from __future__ import annotations

import logging
import time
from typing import Any, Callable

from remp_robot.backends.commands import CommandResult, Status, VacuumCommand
from remp_robot.backends.interfaces import BackendError, Gripper
from remp_robot.config import GripperConfig, VGC10Config

log = logging.getLogger(__name__)

MODE_RELEASE = 0x00
MODE_GRIP = 0x01
MODE_IDLE = 0x02
MAX_VACUUM_PCT = 80.0

_MODBUS_EXCEPTIONS = {1: "illegal function", 2: "illegal data address", 3: "illegal data value",
                      4: "device failure", 10: "gateway path unavailable", 11: "gateway target did not respond"}


def control_word(mode: int, vacuum_pct: float) -> int:
    """The channel control register value: mode in the high byte, target % in the low byte."""
    return ((mode & 0xFF) << 8) | (int(round(vacuum_pct)) & 0xFF if mode == MODE_GRIP else 0)


class VGC10Gripper(Gripper):
    """A :class:`Gripper` on a VGC10 behind an OnRobot Compute Box (Modbus TCP).

    ``client_factory(host, port, timeout_s)`` makes the pymodbus client (injectable;
    default :class:`pymodbus.client.ModbusTcpClient`)."""

    channels = ("A", "B")

    def __init__(self, settings: VGC10Config = VGC10Config(), gripper: GripperConfig = GripperConfig(),
                 client_factory: Callable[..., Any] | None = None):
        """``settings``: the config's ``vgc10`` section; ``gripper``: its ``gripper`` section
        (the vacuum that confirms a grip and how long to wait for it)."""
        self.settings = settings
        self.confirm_pct, self.confirm_timeout_s = gripper.confirm_pct, gripper.confirm_timeout_s
        self.hold_level_pct = gripper.confirm_pct if settings.hold_pct is None else settings.hold_pct
        self._client_factory = client_factory
        self._client = None
        self._gripping: set[str] = set()
        r = settings.registers
        self._cmd_reg = {"A": r.command_a, "B": r.command_b}
        self._vac_reg = {"A": r.vacuum_a, "B": r.vacuum_b}

    @property
    def where(self) -> str:
        return f"OnRobot Compute Box at {self.settings.host}:{self.settings.port} (unit {self.settings.unit_id})"

    # connection ----------------------------------------------------------------------
    def connect(self) -> None:
        if self._connected:
            return
        s = self.settings
        if self._client_factory is None:
            try:
                from pymodbus.client import ModbusTcpClient
            except ImportError:
                from remp_robot.errors import missing_extra

                raise BackendError(missing_extra("the VGC-10 gripper", "pymodbus", "lab")) from None

            client = ModbusTcpClient(s.host, port=s.port, timeout=s.timeout_s, retries=0,
                                     reconnect_delay=0.0)
        else:
            client = self._client_factory(s.host, s.port, s.timeout_s)
        err = None
        try:
            ok = client.connect()
        except Exception as e:  # pymodbus wraps socket errors differently across versions
            ok, err = False, e
        if not ok:
            client.close()
            raise BackendError(f"{self.where}: no Modbus TCP connection within {s.timeout_s:g} s"
                               f"{f' ({err})' if err else ''}: is the Compute Box powered, on this network, "
                               f"and is {s.host} its address?")
        self._client = client
        self._connected = True
        try:
            self._read_vacuum()  # proves the tool answers as this unit id
        except BackendError as e:
            self.disconnect()
            raise BackendError(f"{e} (is the VGC10 plugged into the Compute Box, and is its unit id "
                               f"{s.unit_id}?)") from None
        self._gripping.clear()

    def disconnect(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            finally:
                self._client = None
        self._connected = False

    # modbus --------------------------------------------------------------------------
    def _check(self, resp, what: str):
        if resp is None or (hasattr(resp, "isError") and resp.isError()):
            code = getattr(resp, "exception_code", None)
            name = _MODBUS_EXCEPTIONS.get(code, "error")
            raise BackendError(f"{self.where}: {what} failed: Modbus exception {code} ({name})")
        return resp

    def _read(self, address: int, count: int) -> list[int]:
        from pymodbus.exceptions import ModbusException

        try:
            resp = self._client.read_holding_registers(address, count=count, device_id=self.settings.unit_id)
        except ModbusException as e:
            raise BackendError(f"{self.where}: reading register {address} failed: {e}") from None
        return list(self._check(resp, f"reading register {address}").registers)

    def _write(self, address: int, value: int) -> None:
        from pymodbus.exceptions import ModbusException

        try:
            resp = self._client.write_register(address, value, device_id=self.settings.unit_id)
        except ModbusException as e:
            raise BackendError(f"{self.where}: writing register {address} failed: {e}") from None
        self._check(resp, f"writing register {address} = 0x{value:04X}")

    def _read_vacuum(self) -> dict[str, float]:
        a, b = self._vac_reg["A"], self._vac_reg["B"]
        if b == a + 1:
            ra, rb = self._read(a, 2)
        else:
            ra, rb = self._read(a, 1)[0], self._read(b, 1)[0]
        k = self.settings.vacuum_scale_pct
        return {"A": ra * k, "B": rb * k}

    # interface -----------------------------------------------------------------------
    def vacuum_pct(self) -> dict[str, float]:
        self._require()
        return {ch: round(v, 2) for ch, v in self._read_vacuum().items()}

    def holding(self) -> bool:
        self._require()
        if not self._gripping:
            return False
        vac = self._read_vacuum()
        return all(vac[ch] >= self.hold_level_pct for ch in self._gripping)

    def command(self, cmd: VacuumCommand) -> CommandResult:
        self._require()
        s = self.settings
        t0 = time.monotonic()
        unknown = [ch for ch in cmd.channels if ch not in self.channels]
        if unknown or not cmd.channels:
            return CommandResult(Status.NO_GRIP, 0.0, f"unknown vacuum channel(s) {unknown} (valid: A, B)")
        if not cmd.on:
            for ch in cmd.channels:
                self._write(self._cmd_reg[ch], control_word(MODE_RELEASE, 0))
                self._gripping.discard(ch)
            vac = self._wait(lambda v: all(v[ch] < s.release_pct for ch in cmd.channels), s.release_timeout_s)
            details = {"vacuum_pct": vac}
            if any(vac[ch] >= s.release_pct for ch in cmd.channels):
                return CommandResult(Status.TIMEOUT, time.monotonic() - t0,
                                     f"release: vacuum still {self._fmt(vac, cmd.channels)} after "
                                     f"{s.release_timeout_s:g} s (needs < {s.release_pct:g} %)", details)
            return CommandResult(Status.OK, time.monotonic() - t0, details=details)
        pct = min(max(float(cmd.vacuum_pct), 0.0), MAX_VACUUM_PCT)
        word = control_word(MODE_GRIP, pct)
        for ch in cmd.channels:
            self._write(self._cmd_reg[ch], word)
        vac = self._wait(lambda v: all(v[ch] >= self.confirm_pct for ch in cmd.channels), self.confirm_timeout_s)
        details = {"vacuum_pct": vac, "target_pct_sent": int(round(pct)), "control_word": word}
        open_ = [ch for ch in cmd.channels if vac[ch] < self.confirm_pct]
        if open_:
            self._gripping.clear()
            return CommandResult(Status.NO_GRIP, time.monotonic() - t0,
                                 f"no grip: vacuum {self._fmt(vac, cmd.channels)} after {self.confirm_timeout_s:g} s "
                                 f"(needs {self.confirm_pct:g} %): cup(s) {', '.join(open_)} do not seal", details)
        self._gripping = set(cmd.channels)
        return CommandResult(Status.OK, time.monotonic() - t0, details=details)

    def _wait(self, done: Callable[[dict[str, float]], bool], timeout_s: float) -> dict[str, float]:
        deadline = time.monotonic() + timeout_s
        while True:
            vac = self._read_vacuum()
            if done(vac) or time.monotonic() >= deadline:
                return {ch: round(v, 2) for ch, v in vac.items()}
            time.sleep(self.settings.poll_s)

    @staticmethod
    def _fmt(vac: dict[str, float], channels) -> str:
        return ", ".join(f"{ch} {vac[ch]:.1f} %" for ch in channels)
