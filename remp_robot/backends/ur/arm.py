"""The UR5e on ur_rtde: ``moveL`` / ``moveJ`` run asynchronously and watched every ~10 ms.

Connecting (``connect``):

1. A pre-flight handshake in Python, with socket timeouts: TCP to the RTDE port
   (30004), one RTDE "request protocol version" packet, and its answer; then the
   dashboard server (29999): its greeting and ``is in remote control``.  This is what
   turns "nothing listens" (refused, within ms) and "something accepts but never
   answers" into a clear :class:`BackendError` within ``timeout_s``.  It is needed
   because ur_rtde's constructors have no timeout and, measured here, **hold the GIL
   while they hang**: a worker thread with a join timeout cannot rescue the process
   (the joining thread never runs again), so the guard must come before the call.
2. ``RTDEReceiveInterface`` then ``RTDEControlInterface`` through a small factory
   (:class:`URRtdeFactory`; tests pass fakes with the same method names), a
   ``RuntimeError`` from either becoming a ``BackendError``.
3. The tool: ``setTcp([0, 0, tcp_length_m, 0, 0, 0])`` and, if given, ``setPayload``.

A move is sent with ``asynchronous=True``; the loop then polls, every ``poll_s``:
the safety mode, protective/emergency stop flags and robot mode (RTDE receive), both
connections, the ``watch`` callable (the gripper's grip check), the stop flag, the
async-operation progress (end of move), and a time bound (twice the move's nominal
duration plus ``move_timeout_margin_s``).  Whatever ends it early, the arm is sent
``stopL``/``stopJ`` (when the control connection still lives) and the matching status
comes back with a one-line message.  With ``watchdog_hz`` set, the controller's RTDE
watchdog is set for the move and kicked from the control interface's own process (8 a
period, for as long as this loop keeps polling it: a lease of two periods), so no wait
of this loop starves it; a fake interface without that is kicked from the loop.  **The vacuum is never touched here**: an arm that
stops holding an object keeps holding it.

The real interfaces live in child processes (:mod:`.rtde_host`: ur-rtde 1.6.5 holds the
GIL in its calls and, after a lost link, reconnects by itself in a loop), so every call
answers within ``timeout_s`` or fails.  A lost link - a connection closed, a call that
does not answer, or no new RTDE data for ``link_timeout_s`` (a pulled cable: ur-rtde
itself notices only after its 2.5 s read deadline) - ends both interfaces at once (their
processes are killed: ur-rtde's reconnect attempts end with them), and no stop is claimed
that was not sent.  Moves are then refused until ``connect()``; ``state()`` opens a new
receive interface alone (read-only, pre-flighted, bounded) so the caller can still see
where the arm is, or returns the last known state with mode ``disconnected``.
"""
from __future__ import annotations

import logging
import math
import socket
import struct
import threading
import time
from typing import Any, Callable, Protocol

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status
from remp_robot.backends.interfaces import BackendError, Robot, RobotState, Watch
from remp_robot.backends.ur.rtde_host import HostedInterface, HostedRtdeFactory
from remp_robot.config import URConfig
from remp_robot.errors import ConfigError
from remp_robot.model.transform import matrix_to_rotvec, rotvec_to_matrix

log = logging.getLogger(__name__)

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
RTDE_REQUEST_PROTOCOL_VERSION = 86  # 'V'
RTDE_PROTOCOL_VERSION = 2

# UR safety modes (RTDE safety_mode) and robot modes (robot_mode), from UR's RTDE guide.
SAFETY_MODES = {1: "normal", 2: "reduced", 3: "protective_stop", 4: "recovery", 5: "safeguard_stop",
                6: "system_emergency_stop", 7: "robot_emergency_stop", 8: "violation", 9: "fault",
                10: "validate_joint_id", 11: "undefined", 12: "automatic_mode_safeguard_stop",
                13: "system_three_position_enabling_stop"}
ROBOT_MODES = {-1: "no_controller", 0: "disconnected", 1: "confirm_safety", 2: "booting", 3: "power_off",
               4: "power_on", 5: "idle", 6: "backdrive", 7: "running", 8: "updating_firmware"}
_PROTECTIVE = {3, 5, 12, 13}
_EMERGENCY = {6, 7, 8, 9}
ROBOT_MODE_RUNNING = 7


class RTDEFactory(Protocol):
    """Makes the ur_rtde interfaces for a host (tests pass fakes of the same methods)."""

    def receive(self, host: str) -> Any: ...

    def control(self, host: str) -> Any: ...


URRtdeFactory = HostedRtdeFactory   # the real ur_rtde interfaces, each in a child process

LINK_TIMEOUT_S = 1.5   # no new RTDE data for this long during a move: the link is lost (ur-rtde: 2.5 s)
KICKS_PER_PERIOD_S = 0.125   # a watchdog kick every 1/8 of its period
KICK_LEASE_PERIODS, KICK_LEASE_MIN_S = 2.0, 1.0   # the child kicks this long after the driver's last call


def _discard(iface: Any, lost: bool = True) -> None:
    """End an interface.  Its link lost: in bounded time, a hosted one killed (its reconnects
    end with it), another (a test's fake) asked to disconnect; else ``disconnect()`` (bounded
    for a hosted interface), then its process ended."""
    if iface is None:
        return
    kill = getattr(iface, "kill", None) if lost else None
    try:
        if callable(kill):
            kill("the link was lost")
        else:
            iface.disconnect()
    except Exception as e:  # noqa: BLE001 - dropping or closing a dead link must not hide the real error
        log.debug("%s: %s", "discard" if lost else "disconnect", e)
    close = None if lost else getattr(iface, "close", None)
    if callable(close):
        close()


# --- pre-flight ---------------------------------------------------------------------------
def _open(host: str, port: int, timeout_s: float, what: str) -> socket.socket:
    try:
        return socket.create_connection((host, port), timeout=timeout_s)
    except ConnectionRefusedError:
        raise BackendError(f"robot at {host}: nothing listens on the {what} port {port} (connection refused): "
                           f"is the controller booted, and is {host} its address?") from None
    except socket.timeout:
        raise BackendError(f"robot at {host} did not accept a connection on the {what} port {port} within "
                           f"{timeout_s:g} s: check the cable, the address and this PC's subnet") from None
    except OSError as e:
        raise BackendError(f"robot at {host}: cannot reach the {what} port {port}: {e.strerror or e}") from None


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionResetError("closed by the peer")
        buf += chunk
    return buf


def probe_rtde(host: str, timeout_s: float, port: int = RTDE_PORT) -> None:
    """One RTDE protocol-version request/answer, bounded by ``timeout_s`` per step."""
    sock = _open(host, port, timeout_s, "RTDE")
    try:
        sock.settimeout(timeout_s)
        sock.sendall(struct.pack(">HBH", 5, RTDE_REQUEST_PROTOCOL_VERSION, RTDE_PROTOCOL_VERSION))
        size, kind = struct.unpack(">HB", _recv_exact(sock, 3))
        body = _recv_exact(sock, max(0, size - 3))
    except socket.timeout:
        raise BackendError(f"robot at {host} did not answer the RTDE handshake within {timeout_s:g} s: is Remote "
                           f"Control mode on and the controller fully booted? (port {port} accepts connections "
                           f"but does not answer)") from None
    except OSError as e:
        raise BackendError(f"robot at {host}: the RTDE handshake on port {port} failed: {e}") from None
    finally:
        sock.close()
    if kind != RTDE_REQUEST_PROTOCOL_VERSION or not body:
        raise BackendError(f"robot at {host}: port {port} answered, but not as a UR RTDE server")
    if body[0] == 0:
        raise BackendError(f"robot at {host} refused RTDE protocol version {RTDE_PROTOCOL_VERSION}: "
                           f"controller software too old (ur_rtde needs CB 3.4+ / e-Series)")


def probe_dashboard(host: str, timeout_s: float, port: int = DASHBOARD_PORT) -> bool | None:
    """Whether the arm is in Remote Control (True/False); None when the controller does
    not know the query (CB3 / PolyScope < 5.6)."""
    sock = _open(host, port, timeout_s, "dashboard")
    try:
        sock.settimeout(timeout_s)
        f = sock.makefile("rwb")
        greeting = f.readline()
        if not greeting:
            raise BackendError(f"robot at {host}: the dashboard server on port {port} closed without a greeting")
        f.write(b"is in remote control\n")
        f.flush()
        answer = f.readline().decode(errors="replace").strip().lower()
    except socket.timeout:
        raise BackendError(f"robot at {host}: the dashboard server (port {port}) did not answer within "
                           f"{timeout_s:g} s") from None
    except OSError as e:
        raise BackendError(f"robot at {host}: the dashboard server on port {port} failed: {e}") from None
    finally:
        sock.close()
    if answer in ("true", "false"):
        return answer == "true"
    return None


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


class URRobot(Robot):
    """A :class:`Robot` on a UR e-Series controller through ur_rtde."""

    def __init__(self, settings: URConfig, *, tcp_length_m: float, factory: RTDEFactory | None = None,
                 preflight: bool = True, link_timeout_s: float = LINK_TIMEOUT_S):
        """``settings``: the config's ``ur`` section; ``tcp_length_m``: ``cell.tcp_length_m``;
        ``preflight=False`` only for tests whose fake ``factory`` has no sockets behind it;
        ``link_timeout_s``: no new RTDE data for this long during a move is a lost link."""
        if not settings.host:
            raise ConfigError("--backend ur needs the robot's address: --robot-ip IP or ur.host in the config")
        if not tcp_length_m > 0:
            raise ConfigError(f"cell.tcp_length_m must be positive, got {tcp_length_m!r}")
        self.settings = settings
        self.tcp_length_m = float(tcp_length_m)
        self.preflight = preflight
        self.factory = factory if factory is not None else URRtdeFactory(settings.frequency_hz, settings.timeout_s)
        self.link_timeout_s = float(link_timeout_s)
        self._rc = None          # RTDEControlInterface
        self._rr = None          # RTDEReceiveInterface
        self._control_lost = False
        self._watchdog_on = False
        self._stop_requested = threading.Event()
        self._moving = False
        self._last_state: RobotState | None = None
        self._t0 = time.monotonic()
        self._data_ts: float | None = None     # the last RTDE timestamp seen while watching a move
        self._data_at = 0.0                    # when it was seen (monotonic)
        self._reopen_after = 0.0               # no read-only reconnect before this (monotonic)
        self._seen: dict[str, Any] = {}        # the last _poll()

    @property
    def where(self) -> str:
        return f"robot at {self.settings.host}"

    # --- connection --------------------------------------------------------------------
    def connect(self) -> None:
        if self._connected and not self._control_lost:
            return
        if self._connected:      # after a lost link: everything afresh (the control script is uploaded again)
            self._close_all()
            self._connected = False
        c = self.settings
        if self.preflight:
            probe_rtde(c.host, c.timeout_s)
            if c.require_remote_control:
                remote = probe_dashboard(c.host, c.timeout_s)
                if remote is False:
                    raise BackendError(f"{self.where} is in Local mode: switch it to Remote Control on the "
                                       f"teach pendant (top right: Local -> Remote) and connect again")
        self._rr = self._make("receive", self.factory.receive)
        try:
            self._wait_ready()
            self._rc = self._make("control", self.factory.control)
            if not self._rc.setTcp([0.0, 0.0, self.tcp_length_m, 0.0, 0.0, 0.0]):
                raise BackendError(f"{self.where}: setTcp was refused (is the control script running?)")
            if c.payload_kg is not None and not self._rc.setPayload(c.payload_kg, list(c.payload_cog_m)):
                raise BackendError(f"{self.where}: setPayload({c.payload_kg:g} kg) was refused")
        except BaseException:
            self._close_all()
            raise
        self._control_lost = False
        self._connected = True

    def _wait_ready(self) -> None:
        """Normal safety mode and a running arm before the control script is uploaded (a UR
        reports the new mode a few ms after an unlock); else one line saying what to do."""
        deadline = time.monotonic() + self.settings.ready_timeout_s
        while True:
            why = self._not_ready()
            if why is None:
                return
            if time.monotonic() > deadline:
                raise BackendError(f"{why}, then run the same command again (nothing moved)")
            time.sleep(0.02)

    def _not_ready(self) -> str | None:
        r = self._rr
        sm, rm = int(r.getSafetyMode()), int(r.getRobotMode())
        if r.isEmergencyStopped() or sm in _EMERGENCY:
            log.info("%s: safety mode %s (emergency stop)", self.where, sm)
            return (f"{self.where} is in an emergency stop, held by the safety system: release the e-stop, power the "
                    f"arm on and release the brakes on the pendant")
        if r.isProtectiveStopped() or sm in _PROTECTIVE:
            log.info("%s: safety mode %s (protective stop)", self.where, sm)
            return (f"{self.where} is in a protective stop, held by the safety system: find its cause, unlock it on "
                    f"the pendant")
        if rm != ROBOT_MODE_RUNNING:
            return (f"{self.where} is {str(ROBOT_MODES.get(rm, rm)).replace('_', ' ')} (not running): power the arm on "
                    f"and release the brakes on the pendant")
        return None

    def _make(self, what: str, fn: Callable[[str], Any]):
        try:
            return fn(self.settings.host)
        except RuntimeError as e:
            raise BackendError(f"{self.where}: the RTDE {what} interface could not connect: {_first_line(e)}") from None

    def _close_all(self) -> None:
        for iface in (self._rc, self._rr):
            _discard(iface, self._control_lost)
        self._rc = self._rr = None

    def _lose_link(self) -> None:
        """The link is lost: both interfaces ended now (no reconnects of ur-rtde's own)."""
        self._control_lost = True
        self._watchdog_on = False
        for iface in (self._rc, self._rr):
            _discard(iface)
        self._rc = self._rr = None

    def disconnect(self) -> None:
        if self._rc is not None and not self._control_lost:
            try:
                self._rc.stopScript()
            except Exception as e:
                log.debug("stopScript: %s", e)
        self._close_all()
        self._connected = False

    # --- state -------------------------------------------------------------------------
    def _reconnect_receive(self) -> bool:
        """Read-only reconnect after a lost link: pre-flight, then a new receive interface
        (the old one is dropped).  After a failure, not again for ``timeout_s``."""
        if time.monotonic() < self._reopen_after:
            return False
        _discard(self._rr)
        self._rr = None
        try:
            if self.preflight:
                probe_rtde(self.settings.host, self.settings.timeout_s)
            self._rr = self.factory.receive(self.settings.host)
            if bool(self._rr.isConnected()):
                return True
        except (BackendError, RuntimeError) as e:
            log.warning("%s: read-only reconnect failed: %s", self.where, _first_line(e))
        _discard(self._rr)
        self._rr = None
        self._reopen_after = time.monotonic() + self.settings.timeout_s
        return False

    def _mode_name(self) -> str:
        r = self._rr
        sm = int(r.getSafetyMode())
        if sm in _PROTECTIVE or r.isProtectiveStopped():
            return "protective_stop"
        if sm in _EMERGENCY or r.isEmergencyStopped():
            return "emergency_stop"
        rm = int(r.getRobotMode())
        if rm == ROBOT_MODE_RUNNING:
            return "running"
        return ROBOT_MODES.get(rm, f"robot_mode_{rm}")

    def state(self) -> RobotState:
        self._require()
        try:
            alive = (self._rr is not None and _safe_bool(self._rr.isConnected)) or self._reconnect_receive()
            if alive:
                r = self._rr
                qd = np.asarray(r.getActualQd(), float)
                st = RobotState(q=np.asarray(r.getActualQ(), float),
                                tcp_pose_in_base=np.asarray(r.getActualTCPPose(), float),
                                time_s=float(r.getTimestamp()), mode=self._mode_name(),
                                moving=bool(qd.size and np.abs(qd).max() > 1e-3))
                self._last_state = st
                return st
        except RuntimeError as e:
            log.warning("%s: reading the state failed: %s", self.where, _first_line(e))
        last = self._last_state
        if last is None:   # never read: nothing known, said so (NaN), not an exception
            nan = np.full(6, np.nan)
            return RobotState(q=nan, tcp_pose_in_base=nan.copy(), time_s=float("nan"), mode="disconnected")
        return RobotState(q=last.q, tcp_pose_in_base=last.tcp_pose_in_base, time_s=last.time_s, mode="disconnected")

    # --- motion ------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop now.  During a move the watching loop sends ``stopL`` within ``poll_s``
        (ur_rtde's control interface is not called from two threads at once)."""
        self._stop_requested.set()
        if not self._moving and self._rc is not None and not self._control_lost:
            try:
                self._rc.stopL(self.settings.stop_decel_m_s2)
            except RuntimeError as e:
                log.warning("%s: stopL failed: %s", self.where, _first_line(e))
                self._lose_link()

    def _safety_after_halt(self, wait_s: float = 0.3) -> tuple[Status, str] | None:
        """The safety stop behind a halted script, if any: the safety mode reaches the client
        in a later RTDE package than the program state, so look again for up to ``wait_s``."""
        deadline = time.monotonic() + wait_s
        while True:
            why = self._safety()
            if why is not None or time.monotonic() >= deadline:
                return why
            time.sleep(self.settings.poll_s)

    def _poll(self) -> None:
        """One reading of both interfaces (one exchange each when hosted): the receive
        side's link, clock, safety and robot mode, the control side's link, program state
        and async progress, kept in ``self._seen`` for :meth:`_safety` and the move loop."""
        r = _reads(self._rr, "isConnected", "getTimestamp", "getSafetyMode", "isEmergencyStopped",
                   "isProtectiveStopped", "getRobotMode", "getActualQ")
        c = _reads(self._rc, "isConnected", "isProgramRunning", "getAsyncOperationProgress")
        self._seen = dict(zip(("r_up", "ts", "sm", "estop", "pstop", "rm", "q"), r))
        self._seen.update(zip(("c_up", "running", "progress"), c))
        self._seen["at"] = time.monotonic()

    def joints_seen(self) -> tuple[np.ndarray, float] | None:
        """RTDE's actual joints from the last poll (the move loop polls every ``poll_s``) and
        the monotonic time they were read; None before any.  No I/O: for a viewer on
        another thread, which must not share the driver's link."""
        s = getattr(self, "_seen", None) or {}
        q = s.get("q")
        if q is None or isinstance(q, BaseException):
            return None
        return np.asarray(q, float), float(s.get("at", 0.0))

    def _link_lost(self) -> str | None:
        """Why the link counts as lost (a connection closed, or no new RTDE data for
        ``link_timeout_s``: a pulled cable), or None.  The data clock restarts with each move."""
        s = self._seen
        if not _value(s["r_up"]):
            return "the RTDE receive connection closed"
        if not _value(s["c_up"]):
            return "the RTDE control connection closed"
        ts, now = float(_value(s["ts"])), time.monotonic()
        if ts != self._data_ts:
            self._data_ts, self._data_at = ts, now
        elif now - self._data_at > self.link_timeout_s:
            return f"no RTDE data for {now - self._data_at:.1f} s: a pulled cable or a controller gone"
        return None

    def _safety(self) -> tuple[Status, str] | None:
        """A reason to end the move now, from a fresh :meth:`_poll` of both interfaces."""
        self._poll()
        lost = self._link_lost()
        if lost is not None:
            return Status.CONNECTION_LOST, f"{self.where}: the connection was lost during the move ({lost})"
        s = self._seen
        sm = int(_value(s["sm"]))
        if _value(s["estop"]) or sm in _EMERGENCY:
            return Status.EMERGENCY_STOP, (f"{self.where}: {_stop_name(sm, _EMERGENCY, 'emergency stop')}: release "
                                           f"the e-stop and restart the arm on the pendant")
        if _value(s["pstop"]) or sm in _PROTECTIVE:
            return Status.PROTECTIVE_STOP, (f"{self.where}: {_stop_name(sm, _PROTECTIVE, 'protective stop')}: check "
                                            f"for a collision, then unlock it on the pendant")
        rm = int(_value(s["rm"]))
        if rm != ROBOT_MODE_RUNNING:
            return Status.STOPPED, (f"{self.where}: robot mode is {ROBOT_MODES.get(rm, rm)} (not running): "
                                    f"power the arm on and release the brakes")
        return None

    def _send_stop(self, joint: bool) -> bool:
        """``stopJ``/``stopL``; False when it could not be sent (the control link is gone, or
        the call failed: ur-rtde refuses a stop on a stopped arm by returning, not raising)."""
        if self._control_lost or self._rc is None:
            return False
        try:
            if joint:
                self._rc.stopJ(self.settings.stop_decel_rad_s2)
            else:
                self._rc.stopL(self.settings.stop_decel_m_s2)
        except Exception as e:  # noqa: BLE001 - a link that died under the call: not sent
            log.warning("%s: stop failed: %s", self.where, _first_line(e))
            self._lose_link()
            return False
        return True

    def _unsent_stop(self) -> str:
        if self._watchdog_on:
            return (f"no stop could be sent; the controller's RTDE watchdog stops the arm "
                    f"{1.0 / self.settings.watchdog_hz:.2g} s after the last packet")
        return "no stop could be sent: the arm may finish its move"

    def _set_watchdog(self, hz: float) -> None:
        """The controller stops the program (and the arm) with no input for 1/hz s.  Set
        after the move starts (ur_rtde's moveL(path) re-uploads the script, which drops a
        watchdog set before) and set to 0 (off) once it ends."""
        if self.settings.watchdog_hz <= 0 or self._control_lost or self._rc is None:
            return
        try:
            self._watchdog_on = bool(self._rc.setWatchdog(hz)) and hz > 0
        except RuntimeError as e:
            log.warning("%s: setWatchdog(%g) failed: %s", self.where, hz, _first_line(e))
            self._watchdog_on = False

    def _child_kicks(self, on: bool) -> bool:
        """Kicks from the control interface's own process (:meth:`HostedInterface.watchdog_kicks`),
        8 a watchdog period while this driver keeps polling: then no wait of this loop - a
        slow poll exchange, a grip read, a late wake-up of this process - delays a kick.  Each
        call renews a lease of two periods (at least 1 s): a driver hung beyond that is
        stopped by the controller one period later (a lost link or a dead driver: one period
        after its last packet, as before).  False when the interface is not hosted or the
        call failed (this loop then kicks itself)."""
        kicks = getattr(self._rc, "watchdog_kicks", None)
        if not callable(kicks) or self._control_lost:
            return False
        hz = self.settings.watchdog_hz
        try:
            if on:
                kicks(KICKS_PER_PERIOD_S / hz, max(KICK_LEASE_PERIODS / hz, KICK_LEASE_MIN_S),
                      timeout_s=self.link_timeout_s)
            else:
                kicks(0.0, 0.0, timeout_s=self.link_timeout_s)
        except RuntimeError as e:
            log.warning("%s: watchdog kicks in the control process %s: %s", self.where,
                        "not started" if on else "not ended", _first_line(e))
            return False
        return True

    def _refused_after_loss(self) -> CommandResult | None:
        if self._control_lost or self._rc is None or self._rr is None:
            return CommandResult(Status.CONNECTION_LOST, 0.0,
                                 f"{self.where}: the connection to the controller was lost earlier: start the run "
                                 f"again to reconnect")
        return None

    def _run(self, start: Callable[[], bool], nominal: Callable[[], float], watch: Watch | None, joint: bool,
             what: str) -> CommandResult:
        """Send the move (``start``) and watch it; ``nominal()``: its nominal duration (s)."""
        self._require()
        refused = self._refused_after_loss()
        if refused is not None:
            return refused
        nominal_s = nominal()
        t0 = time.monotonic()
        self._data_ts = None
        child_kicks = False

        def stop() -> str:  # what the message may say: only a stop that was sent is claimed
            return "arm stopped" if self._send_stop(joint) else self._unsent_stop()

        try:
            pre = self._safety()
            if pre is not None:
                return CommandResult(pre[0], 0.0, f"{pre[1]} (the {what} was not sent)")
            before = int(_value(self._seen["progress"]))
            self._stop_requested.clear()
            self._moving = True
            if not start():
                why = self._safety()
                if why is not None:
                    return CommandResult(why[0], time.monotonic() - t0, why[1])
                return CommandResult(Status.STOPPED, time.monotonic() - t0,
                                     f"{self.where}: the controller refused the {what} (control script not running?)")
            self._set_watchdog(self.settings.watchdog_hz)
            child_kicks = self._watchdog_on and self._child_kicks(True)
            deadline = t0 + 2.0 * nominal_s + self.settings.move_timeout_margin_s
            started = False
            next_kick = 0.0
            while True:
                why = self._safety()
                if why is not None:
                    status, msg = why
                    if status is Status.CONNECTION_LOST:   # a stop could not arrive: none is sent or claimed
                        unsent = self._unsent_stop()
                        self._lose_link()
                        return CommandResult(status, time.monotonic() - t0,
                                             f"{msg}; {unsent}, {_vacuum_said(watch)}")
                    return CommandResult(status, time.monotonic() - t0, f"{msg}; {stop()}, {_vacuum_said(watch)}")
                if self._watchdog_on and not child_kicks and time.monotonic() >= next_kick:
                    # each kick spins in ur-rtde until the script is ready (a controller cycle; up to
                    # 3 s on a silent link: bounded here), so 8 per watchdog period, not every poll
                    if isinstance(self._rc, HostedInterface):   # answered in time, else RuntimeError (ended)
                        self._rc.call("kickWatchdog", timeout_s=self.link_timeout_s)
                    else:
                        self._rc.kickWatchdog()
                    next_kick = time.monotonic() + KICKS_PER_PERIOD_S / self.settings.watchdog_hz
                if watch is not None:
                    try:
                        w = watch()
                    except BackendError as e:
                        return CommandResult(Status.CONNECTION_LOST, time.monotonic() - t0,
                                             f"{e}; {stop()} (the grip could not be checked)")
                    if w is not None:
                        return CommandResult(w, time.monotonic() - t0,
                                             f"{self.where}: {what} stopped: {w.value.replace('_', ' ')}; "
                                             f"{stop()}, vacuum left as it was")
                if self._stop_requested.is_set():
                    return CommandResult(Status.STOPPED, time.monotonic() - t0, f"{what} stopped on request: {stop()}")
                if not _value(self._seen["running"]):   # halted on the controller (safety stop, watchdog, error)
                    why = self._safety_after_halt()
                    if why is not None:  # a protective or emergency stop halts the script too: name it
                        return CommandResult(why[0], time.monotonic() - t0,
                                             f"{why[1]}; the controller stopped the arm, {_vacuum_said(watch)}")
                    return CommandResult(Status.STOPPED, time.monotonic() - t0,
                                         f"{self.where}: the control script stopped on the controller during the "
                                         f"{what} (its RTDE watchdog missed a packet, or a runtime error); the "
                                         f"controller stopped the arm, {_vacuum_said(watch)}")
                progress = int(_value(self._seen["progress"]))
                if progress >= 0:
                    started = True
                elif started or progress != before:
                    return CommandResult(Status.OK, time.monotonic() - t0)
                if time.monotonic() > deadline:
                    return CommandResult(Status.TIMEOUT, time.monotonic() - t0,
                                         f"{self.where}: the {what} did not finish within "
                                         f"{deadline - t0:.1f} s (nominal {nominal_s:.1f} s); {stop()}")
                time.sleep(self.settings.poll_s)
        except RuntimeError as e:  # ur_rtde raises RuntimeError when a link dies mid-call (or a call timed out)
            unsent = self._unsent_stop()
            self._lose_link()
            return CommandResult(Status.CONNECTION_LOST, time.monotonic() - t0,
                                 f"{self.where}: the connection was lost during the {what} ({_first_line(e)}); "
                                 f"{unsent}, {_vacuum_said(watch)}")
        finally:
            self._moving = False
            if child_kicks:
                self._child_kicks(False)
            if self._watchdog_on:
                self._set_watchdog(0.0)
                self._watchdog_on = False

    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        n = len(cmd.poses)
        path = [list(map(float, p)) + [cmd.speed_m_s, cmd.accel_m_s2, cmd.blend_m if i < n - 1 else 0.0]
                for i, p in enumerate(cmd.poses)]
        return self._run(lambda: bool(self._rc.moveL(path, True)), lambda: self._nominal_linear_s(cmd), watch,
                         joint=False, what="moveL")

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        q = [float(v) for v in cmd.q]
        return self._run(lambda: bool(self._rc.moveJ(q, cmd.speed_rad_s, cmd.accel_rad_s2, True)),
                         lambda: self._nominal_joint_s(q, cmd), None, joint=True, what="moveJ")

    def _nominal_joint_s(self, q: list[float], cmd: MoveJoints) -> float:
        try:
            dq = float(np.abs(np.asarray(q) - np.asarray(self._rr.getActualQ(), float)).max())
        except (RuntimeError, ValueError):
            dq = 2.0 * math.pi
        return dq / cmd.speed_rad_s + cmd.speed_rad_s / cmd.accel_rad_s2

    def _nominal_linear_s(self, cmd: MoveLinear) -> float:
        try:
            start = list(self._rr.getActualTCPPose())
        except RuntimeError:
            start = list(cmd.poses[0])
        poses = [np.asarray(start, float)] + [np.asarray(p, float) for p in cmd.poses]
        t = 0.0
        for a, b in zip(poses[:-1], poses[1:]):
            lin = float(np.linalg.norm(b[:3] - a[:3]))
            ang = float(np.linalg.norm(matrix_to_rotvec(rotvec_to_matrix(a[3:]).T @ rotvec_to_matrix(b[3:]))))
            t += max(lin, ang) / cmd.speed_m_s
        stops = 1 if cmd.blend_m > 0 else len(cmd.poses)
        return t + stops * 2.0 * cmd.speed_m_s / cmd.accel_m_s2


def _reads(iface: Any, *names: str) -> list[Any]:
    """Argument-less getters of ``iface``: one exchange when hosted; each entry its value
    or the exception it raised (see :func:`_value`).  None (an interface already ended
    after a lost link): not connected, every other read an error."""
    if iface is None:
        return [False if n == "isConnected" else RuntimeError("the RTDE interface was closed: the link was lost")
                for n in names]
    if isinstance(iface, HostedInterface):
        return iface.call_many(names)
    out: list[Any] = []
    for n in names:
        try:
            out.append(getattr(iface, n)())
        except RuntimeError as e:
            out.append(e)
    return out


def _value(v: Any) -> Any:
    """A value read by :func:`_reads`, raising the exception it stands for."""
    if isinstance(v, BaseException):
        raise v
    return v


def _stop_name(sm: int, modes: set[int], name: str) -> str:
    """``protective stop (safety mode 3)``; the flag's own name when the safety mode read
    with it is not (yet) that stop's: the two are separate fields of the RTDE state."""
    if sm in modes:
        return f"{SAFETY_MODES.get(sm, name).replace('_', ' ')} (safety mode {sm})"
    return name


def _vacuum_said(watch: Watch | None) -> str:
    """The vacuum's state after a stop, in words: the arm never touches it; a move that
    watched a grip reads it once more (the gripper's own bounded read)."""
    if watch is None:
        return "vacuum left as it was"
    try:
        w = watch()
    except BackendError as e:
        return f"vacuum left as it was (its state could not be read: {_first_line(e)})"
    if w is None:
        return "vacuum left on, still holding the object"
    return f"vacuum left on, {w.value.replace('_', ' ')}"


def _safe_bool(fn: Callable[[], Any]) -> bool:
    try:
        return bool(fn())
    except RuntimeError:
        return False
