"""The emulated cell: one sim world, the controller, the Compute Box, the camera, and their ports.

:class:`EmulatedCell` builds the world of a case (objects at its start or goal), starts
every server on one loopback address and runs the control thread: each RTDE period it
applies settled gripper commands, runs the control script's step, advances the physics
to the wall clock (the arm moves in real time) and publishes the output snapshot.

The ``emulate fault`` / ``emulate state`` commands talk to it over a JSON-lines channel
on :data:`CONTROL_PORT` (one request line, one answer line).
"""
from __future__ import annotations

import ipaddress
import json
import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from remp_robot.backends.sim.camera import SimCamera
from remp_robot.backends.sim.world import SimWorld
from remp_robot.config import Config
from remp_robot.emulator.arm import EmulatedArm
from remp_robot.emulator.controller import Controller
from remp_robot.emulator.frames import FRAMES_PORT, FrameSource, RenderProcess
from remp_robot.emulator.servers import (DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT, DashboardServer, Links, Listener,
                                         RTDEServer, ScriptServer)
from remp_robot.emulator.vgc10 import EmulatedVacuum, ModbusServer, VGC10Device
from remp_robot.errors import InputError
from remp_robot.geometry.pose_error import goal_errors
from remp_robot.model.scene import Scene

log = logging.getLogger(__name__)

CONTROL_PORT = 50099
MAX_CATCH_UP_STEPS = 48      # physics steps one tick may take to catch up with the wall clock (0.2 s)
MODBUS_PORT = 5020
REST_M, REST_RAD = 1e-4, 2e-3     # net motion over a second of physics below which the world rests
CPU_READ_TICKS = 100         # the control thread's CPU time (``emulate state``'s cpu_s) read every 100 ticks
FAULTS = ("pstop", "estop", "release", "drop", "silent", "vacuum-leak", "camera-stop", "restart")
DEFAULT_FAULT_S = {"drop": 3.0, "silent": 5.0, "restart": 3.0, "camera-stop": 0.0}


def check_loopback(host: str) -> str:
    """Only 127.0.0.0/8: the emulator is a test peer, never a service on a network."""
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise InputError(f"--host {host!r}: give a 127.x.y.z address (only loopback is served)") from None
    if ip.version != 4 or not ip.is_loopback:
        raise InputError(f"--host {host}: only 127.0.0.0/8 is served (e.g. 127.0.0.5)")
    return host


@dataclass(frozen=True)
class EmulatorOptions:
    host: str
    rate_hz: float = 500.0
    version: tuple[int, int, int, int] = (5, 15, 0, 0)
    unlock_delay_s: float = 5.0
    modbus_port: int = MODBUS_PORT
    frames_port: int = FRAMES_PORT
    control_port: int = CONTROL_PORT
    seed: int = 0
    remote_control: bool = True
    ports: dict = field(default_factory=lambda: {"rtde": RTDE_PORT, "dashboard": DASHBOARD_PORT,
                                                 "script": SCRIPT_PORT})


class EmulatedCell:
    def __init__(self, scene: Scene, cfg: Config, state: np.ndarray, opts: EmulatorOptions):
        check_loopback(opts.host)
        self.scene, self.cfg, self.opts = scene, cfg, opts
        self.stop_event = threading.Event()
        self.lock = threading.RLock()
        self.world = SimWorld(scene, np.asarray(state, float), cfg)
        self.arm = EmulatedArm(self.world, cfg.robot_time.wrist_speed_rad_s)
        self.ctrl = Controller(self.arm, opts.version, opts.unlock_delay_s)
        self.ctrl.lock = self.lock
        self.gripper = EmulatedVacuum(lambda: self.world, cfg.gripper, cfg.sim)
        self.gripper.connect()
        self.camera = SimCamera(lambda: self.world, cfg.camera, cfg.sim, np.random.default_rng(opts.seed))
        self.camera.connect()
        self.renderer = RenderProcess(scene, cfg)
        self.frames = FrameSource(self.world, self.camera, self.lock, self.renderer)
        self.vgc = VGC10Device(self.gripper, self.lock, unit_id=cfg.vgc10.unit_id)
        self.links = Links()
        with self.lock:
            self._snap = self.ctrl.snapshot(time.monotonic())
        self.rtde = RTDEServer(self.ctrl, self.links, self.stop_event, opts.rate_hz, lambda: self._snap)
        self.ctrl.input_pending = self.rtde.input_pending
        self.dashboard = DashboardServer(self.ctrl, self.links, self.stop_event, opts.remote_control)
        self.script = ScriptServer(self.ctrl, self.links, self.stop_event)
        h, p = opts.host, opts.ports
        self.listeners = [
            Listener(h, p["rtde"], "rtde", self.rtde.handle, self.links, self.stop_event),
            Listener(h, p["dashboard"], "dashboard", self.dashboard.handle, self.links, self.stop_event),
            Listener(h, p["script"], "script", self.script.handle, self.links, self.stop_event),
            Listener(h, opts.frames_port, "frames", lambda c: self.frames.handle(c, self.stop_event), None,
                     self.stop_event),
            Listener(h, opts.control_port, "control", self._control, None, self.stop_event),
        ]
        self.modbus = ModbusServer(self.vgc, h, opts.modbus_port)
        self._thread = threading.Thread(target=self._loop, name="control-loop", daemon=True)
        self.cpu_s = 0.0
        self._rest_ref: tuple[int, np.ndarray] | None = None     # (physics step, object poses)
        self._resting = False
        self._rest_needed = int(round(1.0 / self.world.dt))

    # --- life cycle ------------------------------------------------------------------------
    def start(self) -> "EmulatedCell":
        started = []
        try:
            for lst in self.listeners:
                lst.start()
                started.append(lst)
            self.modbus.start()
            self.renderer.wait_ready()
        except RuntimeError as e:
            self.stop_event.set()
            raise InputError(str(e)) from None
        except OSError as e:
            self.stop_event.set()
            raise InputError(f"cannot listen on {self.opts.host}: {e.strerror or e} (another emulator on this "
                             f"address?)") from None
        self._thread.start()
        return self

    def close(self) -> None:
        self.stop_event.set()
        self.modbus.stop()
        if self._thread.is_alive():
            self._thread.join(3)
        self.renderer.close()
        with self.lock:
            self.world.close()

    def config_fragment(self) -> dict:
        """The config keys that point ``run --backend ur`` at this emulator."""
        h = self.opts.host
        return {"ur": {"host": h},
                # the emulated Compute Box shares a process with the physics: 1 s, not 0.3 s, per request
                "vgc10": {"host": h, "port": self.opts.modbus_port, "timeout_s": 1.0},
                # a 1280x720 render takes 0.2 s idle and seconds on a loaded box: a longer frame bound
                "realsense": {"frame_server": f"{h}:{self.opts.frames_port}", "warmup_frames": 1,
                              "frame_timeout_s": 10.0}}

    # --- the control thread ---------------------------------------------------------------
    def _loop(self) -> None:
        period = 1.0 / self.opts.rate_hz
        w = self.world
        origin = time.monotonic() - w.time_s
        next_t = time.monotonic()
        cpu0 = time.thread_time()
        ticks = 0
        while not self.stop_event.is_set():
            now = time.monotonic()
            with self.lock:
                self.vgc.apply(now)
                now = time.monotonic()             # a grip may have stepped the world ahead
                self.ctrl.tick(now)
                due = int((now - origin) / w.dt) - w.steps
                if self._quiet():                  # nothing can move: keep the clocks together, step nothing
                    origin, due = now - w.time_s, 0
                elif due > MAX_CATCH_UP_STEPS:     # far behind (a grip stepped ahead, a starved process)
                    origin = now - (w.time_s + MAX_CATCH_UP_STEPS * w.dt)
                    due = MAX_CATCH_UP_STEPS
                for _ in range(max(0, due)):
                    w.step()
                    fault = self.arm.after_step()
                    if fault is not None:
                        self.ctrl.on_arm_fault(*fault)
                self._snap = self.ctrl.snapshot(now)
                self.vgc.publish()
            ticks += 1
            if ticks % CPU_READ_TICKS == 0:        # a system call on some VMs: not every tick
                self.cpu_s = time.thread_time() - cpu0
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def _quiet(self) -> bool:
        """Nothing can move: the arm stands, nothing is held, the vacuum has settled and no
        object has moved (net) more than :data:`REST_M` / :data:`REST_RAD` over the last second
        of physics (then the physics is not stepped: it would not change; contact jitter keeps
        the objects' instantaneous speeds above any small threshold, and their slow creep is
        the solver's, not the table's)."""
        g = self.gripper
        if self.arm.motion is not None or g.held is not None or not g.settled():
            self._rest_ref, self._resting = None, False
            return False
        if self._resting:
            return True
        w = self.world
        ref = self._rest_ref
        if ref is None or w.steps - ref[0] >= self._rest_needed:
            poses = np.array(list(w.object_poses().values())).reshape(-1, 3)
            if ref is not None and poses.shape == ref[1].shape:
                d = np.abs(poses - ref[1])
                d[:, 2] = np.abs((d[:, 2] + np.pi) % (2 * np.pi) - np.pi)
                if not d.size or (d[:, :2].max() <= REST_M and d[:, 2].max() <= REST_RAD):
                    self._resting = True
                    return True
            self._rest_ref = (w.steps, poses)
        return False

    # --- fault / state channel -------------------------------------------------------------
    def fault(self, kind: str, seconds: float | None = None) -> str:
        s = DEFAULT_FAULT_S.get(kind, 0.0) if seconds is None else float(seconds)
        with self.lock:
            c = self.ctrl
            if kind == "pstop":
                c.protective_stop("emulated fault: protective stop")
                return "protective stop"
            if kind == "estop":
                c.emergency_stop("emulated fault: e-stop pressed")
                return "emergency stop"
            if kind == "release":
                return c.release_estop()
            if kind == "vacuum-leak":
                held = self.gripper.leak()
                return f"vacuum leak: {held or 'nothing held'}"
            if kind == "camera-stop":
                self.frames.stop(s or None)
                return f"camera stopped{f' for {s:g} s' if s else ''}"
            if kind == "restart":
                c.restart()
        if kind in ("drop", "restart"):
            self.links.drop(s)
            return f"{kind}: connections reset, refused for {s:g} s"
        if kind == "silent":
            self.links.go_silent(s)
            return f"silent for {s:g} s"
        raise InputError(f"unknown fault {kind!r} (one of {', '.join(FAULTS)})")

    def state(self) -> dict:
        with self.lock:
            st = self.world.state()
            held = self.gripper.held
            vac = self.gripper.vacuum_pct()
            d = self.ctrl.state_dict()
        errs = goal_errors(self.scene, st)
        tol_m, tol_rad = self.cfg.execution.position_tolerance_m, self.cfg.execution.angle_tolerance_rad
        return {"success": all(e.within(tol_m, tol_rad) for e in errs.values()),
                "objects": {oid: {"position_error_m": e.position_m, "angle_error_rad": e.angle_rad,
                                  "pose": [round(float(x), 6) for x in st[i]]}
                            for i, (oid, e) in enumerate(errs.items())},
                **d, "held": held, "vacuum_pct": vac, "scene": self.scene.name,
                "cpu_s": round(self.cpu_s, 3), "uptime_s": round(time.monotonic() - self.ctrl.t0, 3)}

    def _control(self, conn: socket.socket) -> None:
        conn.settimeout(5.0)
        f = conn.makefile("rwb")
        line = f.readline()
        if not line:
            return
        try:
            req = json.loads(line)
            if req.get("op") == "fault":
                ans = {"ok": True, "message": self.fault(str(req.get("kind")), req.get("seconds"))}
            elif req.get("op") == "state":
                ans = {"ok": True, "state": self.state()}
            else:
                ans = {"ok": False, "message": f"unknown request {req!r}"}
        except (ValueError, InputError) as e:
            ans = {"ok": False, "message": str(e)}
        f.write((json.dumps(ans) + "\n").encode())
        f.flush()


def ask(host: str, request: dict, timeout_s: float = 5.0, port: int = CONTROL_PORT) -> dict:
    """One request to a running emulator's control channel (bounded by ``timeout_s``)."""
    check_loopback(host)
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as s:
            s.settimeout(timeout_s)
            f = s.makefile("rwb")
            f.write((json.dumps(request) + "\n").encode())
            f.flush()
            line = f.readline()
    except (OSError, socket.timeout) as e:
        raise InputError(f"no emulator answers on {host}:{port} ({e}): start `remp-robot emulate serve "
                         f"--host {host}` first") from None
    if not line:
        raise InputError(f"the emulator on {host}:{port} closed without an answer")
    return json.loads(line)


def write_config(path: Path, fragment: dict) -> None:
    import yaml

    from remp_robot.model.files import atomic_write

    atomic_write(path, yaml.safe_dump(fragment, sort_keys=False))
