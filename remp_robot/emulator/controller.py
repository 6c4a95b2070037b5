"""The emulated UR controller: robot, safety and program state, and ur_rtde's control script.

Everything here runs under :attr:`Controller.lock`; the socket servers call in with it
held, the control thread calls :meth:`Controller.tick` once per RTDE period.

The control script (what ur_rtde uploads on port 30003) is not interpreted: its protocol
is.  Once a program containing ur_rtde's main loop is running, every tick reads
``input_int_register_0`` like the script's ``rtde_cmd()``: 0 -> ready (``output_int_register_0``
= 1); a new command is run once and answered done (2); realtime commands answer ready
at once.  Moves run in the script's "move thread" (asynchronous) or block the loop until
they end (synchronous).  ``output_int_register_2`` is written exactly as the script's
``write_async_progress_register`` does (operation id, write count, running bit,
waypoint index).  The path of ``moveL(path)`` / ``moveJ(path)`` is read from the
uploaded text (the lines injected into ``exec_move_path``).

State changes a real e-Series makes, and how they are emulated:

* protective stop (a fault, or an arm link pressed into something): the arm decelerates
  along its path within ~50 ms, safety mode 3, the program halts; unlocking
  (dashboard ``unlock protective stop``) is refused until ``unlock_delay_s`` after it.
* emergency stop: the arm stops, safety mode 7 (robot e-stop), the program halts, the
  arm is powered off; after the release: power on, brake release (dashboard).
* watchdog (command 35, ``rtde_set_watchdog(..., "stop")``): with no update of
  ``input_int_register_0`` for ``1/f`` s the program stops and the arm decelerates.  A
  real controller's real-time loop never stalls; this one's control thread can (a loaded
  machine, a grip stepping the world ahead), while the client's packets wait unread in
  the socket or a read package waits for the lock.  So the watchdog is measured against
  the arrival of the packages: it counts from the last one read (:meth:`input_arrived`,
  stamped by the RTDE thread before it takes the lock) and does not fire while one has
  arrived and waits unread (``input_pending``, the RTDE server's: bytes in a control
  connection's socket; never during a link's silence).  A silent client is still stopped
  ``1/f`` s (wall clock, plus a tick) after its last packet.
* a lost link does not stop a running program (the move goes on).
"""
from __future__ import annotations

import logging
import re
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from remp_robot.emulator.arm import EmulatedArm, Motion, Waypoint

log = logging.getLogger(__name__)

# robot modes, safety modes, runtime states (UR's RTDE guide)
POWER_OFF, POWER_ON, IDLE, RUNNING = 3, 4, 5, 7
SAFETY_NORMAL, SAFETY_PROTECTIVE, SAFETY_ROBOT_ESTOP = 1, 3, 7
RT_STOPPED, RT_PLAYING = 1, 2
ROBOT_MODE_NAMES = {3: "POWER_OFF", 4: "POWER_ON", 5: "IDLE", 7: "RUNNING"}
SAFETY_NAMES = {1: "NORMAL", 3: "PROTECTIVE_STOP", 7: "ROBOT_EMERGENCY_STOP"}
# safety_status_bits per safety mode: normal; protective stopped, stopped due to safety; emergency stopped
# (robot), emergency stopped, stopped due to safety
_SAFETY_BITS = {SAFETY_NORMAL: 1, SAFETY_PROTECTIVE: (1 << 2) | (1 << 10),
                SAFETY_ROBOT_ESTOP: (1 << 6) | (1 << 7) | (1 << 10)}

CMD_MOVEJ, CMD_MOVEL, CMD_SET_PAYLOAD, CMD_SET_TCP, CMD_PSTOP = 1, 3, 17, 29, 31
CMD_STOPL, CMD_STOPJ, CMD_WATCHDOG, CMD_MOVE_PATH, CMD_STOP_SCRIPT = 33, 34, 35, 45, 255
REALTIME_CMDS = {24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}

SAFETY_STOP_DECEL_M_S2 = 6.0        # a protective / emergency stop: ~50 ms from travel speed
SAFETY_STOP_DECEL_RAD_S2 = 20.0
WATCHDOG_STOP_DECEL_RAD_S2 = 10.0
PROGRAM_START_S = 0.02              # upload to PLAYING
POWER_ON_S = 0.3
BRAKE_RELEASE_S = 0.3

_OUT_INT_NAMES = tuple(f"output_int_register_{i}" for i in range(3))
_OUT_DOUBLE_NAMES = tuple(f"output_double_register_{i}" for i in range(6))
_TEMPERATURES, _VOLTAGES, _GRAVITY = [32.0] * 6, [47.5] * 6, [0.0, 0.0, -9.81]

_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PATH_LINE = re.compile(rf"^\s*move([jl])\((p?)\[([^\]]*)\],\s*a=({_FLOAT}),\s*v=({_FLOAT}),\s*r=({_FLOAT})\)\s*$")


def parse_program(text: str) -> tuple[str, bool, list[Waypoint]]:
    """(name, is ur_rtde's control script, the path injected into ``exec_move_path``)."""
    m = re.match(r"\s*def\s+(\w+)\s*\(", text)
    name = m.group(1) if m else "<script>"
    is_rtde = "def rtde_cmd():" in text and "signal_ready()" in text
    path: list[Waypoint] = []
    body = re.search(r"def exec_move_path\(\):\n(.*?)\n\s*end\n", text, re.S)
    if body:
        for line in body.group(1).splitlines():
            pm = _PATH_LINE.match(line)
            if pm:
                vals = tuple(float(x) for x in pm.group(3).split(","))
                path.append(Waypoint("l" if pm.group(1) == "l" else "j", vals, float(pm.group(5)),
                                     float(pm.group(4)), float(pm.group(6))))
    return name, is_rtde, path


@dataclass
class Program:
    name: str
    is_rtde: bool
    path: list[Waypoint]
    start_at: float
    playing: bool = False
    executing: bool = False
    blocking: Motion | None = None      # a synchronous move the main loop waits for
    move_thread: Motion | None = None   # the asynchronous move thread's motion
    progress_sent: int = -1
    move_is_path: bool = False
    watchdog_hz: float = 0.0
    async_wr_count: int = 0
    async_op_id: int = 0


@dataclass
class Registers:
    in_int: list[int] = field(default_factory=lambda: [0] * 48)
    in_double: list[float] = field(default_factory=lambda: [0.0] * 48)
    out_int: list[int] = field(default_factory=lambda: [0] * 48)
    out_double: list[float] = field(default_factory=lambda: [0.0] * 48)


class Controller:
    def __init__(self, arm: EmulatedArm, version: tuple[int, int, int, int], unlock_delay_s: float = 5.0,
                 serial: str = "20235500042"):
        self.lock = threading.RLock()
        self.arm = arm
        self.version = version
        self.unlock_delay_s = unlock_delay_s
        self.serial = serial
        self.t0 = time.monotonic()
        self.regs = Registers()
        self.robot_mode = RUNNING
        self.safety_mode = SAFETY_NORMAL
        self.program: Program | None = None
        self.last_program = "<unnamed>"
        self._pstop_at = 0.0
        self._pending: list[tuple[float, str]] = []       # (when, transition)
        self._wd_last_update = time.monotonic()
        self._wd_arrival = float("-inf")             # the last watchdog input read off a socket
        self.input_pending: Callable[[], bool] = lambda: False   # a watchdog input arrived, not yet applied
        self.payload = (0.0, (0.0, 0.0, 0.0))
        self.tool_out = 0
        self.std_out = 0
        self.log: list[str] = []                           # what happened, for `emulate state`

    # --- inputs from RTDE ------------------------------------------------------------------
    def input_arrived(self, t: float) -> None:
        """A package for ``input_int_register_0`` was read at ``t`` (called without the lock,
        before the package waits for it: its arrival counts for the watchdog)."""
        self._wd_arrival = t

    def apply_inputs(self, values: dict, now: float) -> None:
        r = self.regs
        for name, v in values.items():
            if name.startswith("input_int_register_"):
                i = int(name.rsplit("_", 1)[1])
                r.in_int[i] = int(v)
                if i == 0:
                    self._wd_last_update = now
            elif name.startswith("input_double_register_"):
                r.in_double[int(name.rsplit("_", 1)[1])] = float(v)
        for prefix, attr in (("tool", "tool_out"), ("standard", "std_out")):
            if f"{prefix}_digital_output_mask" in values:
                m, o = int(values[f"{prefix}_digital_output_mask"]), int(values.get(f"{prefix}_digital_output", 0))
                setattr(self, attr, (getattr(self, attr) & ~m) | (o & m))

    # --- programs ------------------------------------------------------------------------
    def upload(self, text: str, now: float) -> None:
        name, is_rtde, path = parse_program(text)
        if self.program is not None:
            self._end_program("replaced by a new program", now)
        if self.robot_mode != RUNNING or self.safety_mode != SAFETY_NORMAL:
            self._note(f"program {name} not started: robot mode {ROBOT_MODE_NAMES.get(self.robot_mode)}, "
                       f"safety {SAFETY_NAMES.get(self.safety_mode)}")
            return
        if not is_rtde:
            self._note(f"program {name}: not ur_rtde's control script; the emulator does not interpret URScript")
        self.program = Program(name, is_rtde, path, now + PROGRAM_START_S)
        self.last_program = name

    def _end_program(self, why: str, now: float, decel: float | None = None) -> None:
        prog = self.program
        if prog is None:
            return
        self.program = None
        if self.arm.moving:
            self.arm.stop(decel or WATCHDOG_STOP_DECEL_RAD_S2)
        self._note(f"program {prog.name} stopped: {why}")

    @property
    def program_running(self) -> bool:
        return self.program is not None and self.program.playing

    def stop_program(self, why: str) -> None:
        self._end_program(why, time.monotonic())

    # --- safety ---------------------------------------------------------------------------
    def protective_stop(self, why: str) -> None:
        if self.safety_mode != SAFETY_NORMAL:
            return
        now = time.monotonic()
        self.safety_mode = SAFETY_PROTECTIVE
        self._pstop_at = now
        self._safety_stop()
        self._end_program(f"protective stop ({why})", now, SAFETY_STOP_DECEL_RAD_S2)
        self._note(f"protective stop: {why}")

    def emergency_stop(self, why: str = "e-stop pressed") -> None:
        now = time.monotonic()
        self.safety_mode = SAFETY_ROBOT_ESTOP
        self._safety_stop()
        self._end_program(f"emergency stop ({why})", now, SAFETY_STOP_DECEL_RAD_S2)
        self._pending.append((now + 0.1, "power_off"))
        self._note(f"emergency stop: {why}")

    def _safety_stop(self) -> None:
        if self.arm.motion is not None:
            decel = SAFETY_STOP_DECEL_M_S2 if self.arm.motion.kind == "moveL" else SAFETY_STOP_DECEL_RAD_S2
            self.arm.stop(decel)

    def unlock_protective_stop(self) -> str:
        if self.safety_mode == SAFETY_PROTECTIVE:
            since = time.monotonic() - self._pstop_at
            if since < self.unlock_delay_s:
                return (f"Cannot unlock protective stop until {self.unlock_delay_s:g}s after occurrence. "
                        f"Always inspect cause of protective stop before unlocking")
            self.safety_mode = SAFETY_NORMAL
            self._note("protective stop unlocked")
        return "Protective stop releasing"

    def release_estop(self) -> str:
        if self.safety_mode == SAFETY_ROBOT_ESTOP:
            self.safety_mode = SAFETY_NORMAL
            self.robot_mode = POWER_OFF
            self._note("e-stop released: the arm is powered off")
            return "e-stop released; power on and release the brakes"
        if self.safety_mode == SAFETY_PROTECTIVE:
            return self.unlock_protective_stop()
        return "nothing to release"

    def power_on(self) -> str:
        if self.safety_mode == SAFETY_ROBOT_ESTOP:
            return "Cannot power on: emergency stop active"
        if self.robot_mode == POWER_OFF:
            self.robot_mode = POWER_ON
            self._pending.append((time.monotonic() + POWER_ON_S, "idle"))
        return "Powering on"

    def power_off(self) -> str:
        self._end_program("powered off", time.monotonic(), SAFETY_STOP_DECEL_RAD_S2)
        self.arm.halt()
        self.robot_mode = POWER_OFF
        return "Powering off"

    def brake_release(self) -> str:
        if self.robot_mode == IDLE:
            self._pending.append((time.monotonic() + BRAKE_RELEASE_S, "running"))
        return "Brake releasing"

    def restart(self) -> None:
        """A controller reboot: programs, registers and watchdog gone, the arm powered off."""
        self._end_program("controller restart", time.monotonic(), SAFETY_STOP_DECEL_RAD_S2)
        self.arm.halt()
        self.regs = Registers()
        self.robot_mode = POWER_OFF
        self.safety_mode = SAFETY_NORMAL
        self._pending.clear()
        self._note("controller restarted: the arm is powered off")

    def _note(self, text: str) -> None:
        log.info(text)
        self.log.append(f"{time.monotonic() - self.t0:8.3f} {text}")
        del self.log[:-200]

    # --- the control script's main loop ------------------------------------------------------
    def _write_async(self, prog: Program, value: int) -> None:
        prog.async_wr_count = (prog.async_wr_count + 1) % 128
        if value == 0:
            prog.async_op_id = (prog.async_op_id + 1) % 128
        reg = prog.async_wr_count * 65536 + prog.async_op_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self.regs.out_int[2] = reg

    def _stop_async_move(self, prog: Program) -> None:
        if prog.move_thread is not None:
            prog.move_thread = None
            self._write_async(prog, -1)

    def _start_move(self, prog: Program, waypoints: list[Waypoint], is_async: bool, is_path: bool = False) -> None:
        self._stop_async_move(prog)
        if not waypoints:
            return
        m = (self.arm.move_linear if waypoints[0].kind == "l" else self.arm.move_joints)(waypoints)
        if is_async:
            prog.move_thread = m
            prog.move_is_path = is_path
            prog.progress_sent = -1
            self._write_async(prog, 0)
        else:
            prog.blocking = m

    def _process(self, prog: Program, cmd: int, now: float) -> bool:
        r = self.regs
        d = r.in_double
        if cmd in (CMD_MOVEJ, CMD_MOVEL):
            self._start_move(prog, [Waypoint("j" if cmd == CMD_MOVEJ else "l", tuple(d[0:6]), d[6], d[7])],
                             r.in_int[1] == 1)
        elif cmd == CMD_MOVE_PATH:
            self._start_move(prog, prog.path, r.in_int[1] == 1, is_path=True)
        elif cmd in (CMD_STOPL, CMD_STOPJ):
            self._stop_async_move(prog)
            self.arm.stop(max(d[0], 1e-3))
            if r.in_int[1] != 1 and self.arm.motion is not None:
                prog.blocking = self.arm.motion           # a synchronous stop is done at standstill
        elif cmd == CMD_SET_TCP:
            self.arm.tcp_offset = np.array(d[0:6], float)
        elif cmd == CMD_SET_PAYLOAD:
            self.payload = (d[0], (d[1], d[2], d[3]))
        elif cmd == CMD_WATCHDOG:
            prog.watchdog_hz = float(d[0])
            self._wd_last_update = now
            self._note(f"watchdog set to {prog.watchdog_hz:g} Hz" if prog.watchdog_hz > 0 else "watchdog off")
        elif cmd == CMD_PSTOP:
            self.protective_stop("protective_stop() called by the program")
            return False
        elif cmd == CMD_STOP_SCRIPT:
            self._end_program("stop script command", now)
            return False
        else:
            log.debug("command %d: not emulated (answered done)", cmd)
        if prog.blocking is None:
            r.out_int[0] = 2
        return True

    def _script_step(self, now: float) -> None:
        prog = self.program
        if prog is None:
            return
        if not prog.playing:
            if now < prog.start_at:
                return
            prog.playing = True
            self._wd_last_update = now
            if prog.is_rtde:
                self._write_async(prog, -1)       # reset_async_progress()
                self.regs.out_int[0] = 1           # signal_ready()
        if not prog.is_rtde:
            return
        last = max(self._wd_last_update, self._wd_arrival)
        if prog.watchdog_hz > 0 and now - last > 1.0 / prog.watchdog_hz and not self.input_pending():
            self._end_program(f"RTDE watchdog: no input for {now - last:.3f} s "
                              f"(minimum {prog.watchdog_hz:g} Hz)", now)
            return
        m = prog.move_thread
        if m is not None:
            if self.arm.motion is not m:                  # finished (or replaced)
                prog.move_thread = None
                self._write_async(prog, -1)
            elif prog.move_is_path:                       # exec_move_path: signal_async_progress(i)
                k = m.progress(m.t)
                while prog.progress_sent < k:
                    prog.progress_sent += 1
                    self._write_async(prog, prog.progress_sent)
        if prog.blocking is not None:
            if self.arm.motion is prog.blocking:
                return
            prog.blocking = None
            self.regs.out_int[0] = 2                      # the synchronous move's done
            prog.executing = True
            return
        cmd = self.regs.in_int[0]
        if cmd in REALTIME_CMDS:
            self._process(prog, cmd, now)
            self.regs.out_int[0] = 1
        elif cmd == 0:
            prog.executing = False
            self.regs.out_int[0] = 1
        elif not prog.executing:
            prog.executing = True
            self._process(prog, cmd, now)

    # --- the control tick ------------------------------------------------------------------
    def tick(self, now: float) -> None:
        for item in [x for x in self._pending if x[0] <= now]:
            self._pending.remove(item)
            what = item[1]
            if what == "power_off":
                self.arm.halt()
                self.robot_mode = POWER_OFF
            elif what == "idle" and self.robot_mode == POWER_ON:
                self.robot_mode = IDLE
            elif what == "running" and self.robot_mode == IDLE and self.safety_mode == SAFETY_NORMAL:
                self.robot_mode = RUNNING
        self._script_step(now)

    def on_arm_fault(self, kind: str, why: str) -> None:
        if kind == "collision":
            self.protective_stop(why)
        else:
            self._end_program(f"runtime error: {why}", time.monotonic())

    # --- outputs ------------------------------------------------------------------------
    def safety_status_bits(self) -> int:
        return _SAFETY_BITS.get(self.safety_mode, 0)

    def robot_status_bits(self) -> int:
        return (1 if self.robot_mode >= POWER_ON else 0) | (2 if self.program_running else 0)

    def snapshot(self, now: float) -> dict:
        """The output values that change (everything else reads as zeros); vectors as lists."""
        arm = self.arm
        q = arm.q_cmd.tolist()
        qd = arm.qd_cmd.tolist()
        tcp = arm.tcp_pose().tolist()
        jm = 253 if self.robot_mode == RUNNING else (250 if self.robot_mode == IDLE else 239)
        out = {
            "timestamp": now - self.t0, "actual_q": q, "target_q": q, "actual_qd": qd, "target_qd": qd,
            "actual_TCP_pose": tcp, "target_TCP_pose": tcp, "actual_TCP_speed": arm.tcp_speed().tolist(),
            "robot_mode": self.robot_mode, "safety_mode": self.safety_mode, "safety_status": self.safety_mode,
            "joint_mode": [jm] * 6, "runtime_state": RT_PLAYING if self.program_running else RT_STOPPED,
            "robot_status_bits": self.robot_status_bits(), "safety_status_bits": self.safety_status_bits(),
            "speed_scaling": 1.0, "target_speed_fraction": 1.0, "actual_main_voltage": 48.0,
            "actual_robot_voltage": 48.0 if self.robot_mode >= POWER_ON else 0.0, "actual_robot_current": 0.6,
            "joint_temperatures": _TEMPERATURES, "actual_joint_voltage": _VOLTAGES,
            "payload": self.payload[0], "payload_cog": list(self.payload[1]),
            "actual_digital_output_bits": self.std_out | (self.tool_out << 16),
            "actual_tool_accelerometer": _GRAVITY, "actual_execution_time": 0.3,
        }
        out.update(zip(_OUT_INT_NAMES, self.regs.out_int))
        out.update(zip(_OUT_DOUBLE_NAMES, self.regs.out_double))
        return out

    def state_dict(self) -> dict:
        m = self.arm.motion
        return {"safety_mode": SAFETY_NAMES.get(self.safety_mode, str(self.safety_mode)).lower(),
                "robot_mode": ROBOT_MODE_NAMES.get(self.robot_mode, str(self.robot_mode)).lower(),
                "program_running": self.program_running,
                "watchdog_hz": self.program.watchdog_hz if self.program else 0.0,
                "motion": None if m is None else {"kind": m.kind, "speed": m.v, "waypoints": m.n_waypoints,
                                                  "stopping": m.decel_per_s is not None},
                "tcp_pose": [round(float(x), 6) for x in self.arm.tcp_pose()],
                "q": [round(float(x), 6) for x in self.arm.q_cmd],
                "events": self.log[-30:]}
