"""The OnRobot Compute Box with a VGC-10 over Modbus TCP, on the sim world's suction cups.

Holding registers as the lab driver uses them (``remp_robot.backends.ur.vgc10``): 0 / 1
channel control (mode in the high byte, target % in the low byte), 2 current limit,
258 / 259 actual vacuum in per mille.  The vacuum is the sim gripper's: it builds only on
a sealed grip (both cups on one object's top face); an open cup reads ~1 %.

The driver writes channel A and then channel B; the two writes become one grip command
of the sim gripper (so one suction constraint holds the object) once no further write
has come for :data:`SETTLE_S`, applied by the control thread with the world's lock held.
"""
from __future__ import annotations

import asyncio
import logging
import threading
import time

from remp_robot.backends.commands import VacuumCommand
from remp_robot.backends.sim.vacuum import SimVacuumGripper

log = logging.getLogger(__name__)

REG_A, REG_B, REG_CURRENT, REG_VAC_A, REG_VAC_B = 0, 1, 2, 258, 259
MODE_RELEASE, MODE_GRIP, MODE_IDLE = 0x00, 0x01, 0x02
SETTLE_S = 0.01


class EmulatedVacuum(SimVacuumGripper):
    """The sim gripper plus the faults an operator or a worn cup causes."""

    def settled(self) -> bool:
        """Every channel's vacuum at its goal (the sim model's: the target on a seal, a leak
        level on an open cup, 0 when released)."""
        return all(abs(self._level[ch] - self._goal(ch)) <= 0.05 for ch in self.channels)

    def leak(self) -> str | None:
        """A seal gives way: the held object drops and the vacuum falls.  Returns its id."""
        held = self.held
        if held is None and not any(self._sealed_on.values()):
            return None
        self.lost_reason = f"vacuum leak on {held or 'the cups'} (emulated fault)"
        self._drop(unseal=True)
        log.info(self.lost_reason)
        return held or ""


class VGC10Device:
    """The registers, the pending channel commands and their application to the gripper."""

    def __init__(self, gripper: EmulatedVacuum, lock: threading.RLock, unit_id: int = 65):
        self.gripper, self.lock, self.unit_id = gripper, lock, unit_id
        self.words = {"A": 0, "B": 0}
        self._applied = {"A": 0, "B": 0}
        self._last_write = 0.0
        self._published = (0, 0)
        self.publish()

    def write(self, address: int, value: int) -> None:
        with self.lock:
            if address == REG_A:
                self.words["A"] = value
            elif address == REG_B:
                self.words["B"] = value
            self._last_write = time.monotonic()

    def vacuum_per_mille(self) -> tuple[int, int]:
        """The vacuum the control thread published at its last tick: a Modbus read never waits
        for the world's lock (a tick catching up on physics holds it for tens of ms; on a
        starved machine grip reads then missed their 1 s timeout)."""
        return self._published

    def publish(self) -> None:
        """Called by the control thread (lock held) after each tick's physics."""
        v = self.gripper.vacuum_pct()
        self._published = (int(round(v["A"] * 10)), int(round(v["B"] * 10)))

    def apply(self, now: float) -> None:
        """Called by the control thread (lock held): turn settled writes into a grip/release."""
        if self.words == self._applied or now - self._last_write < SETTLE_S:
            return
        grip = {ch: (w >> 8) == MODE_GRIP for ch, w in self.words.items()}
        changed = [ch for ch in self.words if self.words[ch] != self._applied[ch]]
        self._applied = dict(self.words)
        on = [ch for ch in changed if grip[ch]]
        off = [ch for ch in changed if not grip[ch]]
        if off:
            self.gripper.command(VacuumCommand(False, tuple(off)))
        if on:
            pct = max(self.words[ch] & 0xFF for ch in on)
            res = self.gripper.command(VacuumCommand(True, tuple(on), float(min(pct, 80))))
            log.info("grip %s at %d %%: %s %s", ",".join(on), pct, res.status.value, res.message)


class ModbusServer:
    """pymodbus's TCP server for :class:`VGC10Device`, in its own thread and event loop."""

    def __init__(self, device: VGC10Device, host: str, port: int):
        self.device, self.host, self.port = device, host, port
        self._loop = asyncio.new_event_loop()
        self._server = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="modbus", daemon=True)

    async def _action(self, fc, start, address, count, regs, values):
        if values:
            for i, v in enumerate(values):
                self.device.write(address + i, int(v))
            return None
        if address <= REG_VAC_B and address + count > REG_VAC_A:
            a, b = self.device.vacuum_per_mille()
            for reg, val in ((REG_VAC_A, a), (REG_VAC_B, b)):
                if 0 <= reg - start < len(regs):
                    regs[reg - start] = val
        return None

    def _run(self) -> None:
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        asyncio.set_event_loop(self._loop)

        async def main():
            dev = SimDevice(self.device.unit_id, simdata=[SimData(0, count=300, values=0,
                                                                  datatype=DataType.REGISTERS)],
                            action=self._action)
            self._server = ModbusTcpServer(dev, address=(self.host, self.port))
            self._ready.set()
            await self._server.serve_forever()

        try:
            self._loop.run_until_complete(main())
        except BaseException as e:  # reported by start()
            self._error = e
            self._ready.set()

    def start(self, timeout_s: float = 30.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error is not None:
            raise RuntimeError(f"Modbus server on {self.host}:{self.port} did not start: {self._error}")

    def stop(self) -> None:
        if self._server is not None and self._loop.is_running():
            try:
                asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop).result(3)
            except Exception as e:  # shutting down must not hide why we stop
                log.debug("modbus shutdown: %s", e)
        self._thread.join(3)
