"""The controller's sockets: RTDE (30004), dashboard (29999), script (30003), and link faults.

Each port has a listener thread and a thread per connection.  :class:`Links` holds the
link faults shared by the UR ports: ``drop`` (every connection reset, new ones refused
for a while: a switch or controller that went away), ``silent`` (a pulled cable:
connections are accepted and never answered, nothing that was sent arrives; at its end
the connections that lived through it are closed, as the controller's TCP gives up on
them).
"""
from __future__ import annotations

import logging
import re
import select
import socket
import struct
import threading
import time
from typing import Callable, Iterator

from remp_robot.emulator import rtde_wire as w
from remp_robot.emulator.controller import ROBOT_MODE_NAMES, SAFETY_NAMES, Controller

log = logging.getLogger(__name__)

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003
_QUICKACK = getattr(socket, "TCP_QUICKACK", None)


def quickack(sock: socket.socket) -> None:
    """Re-arm TCP_QUICKACK (Linux clears it after each ACK): without it, back-to-back
    client packets can wait ~40 ms for a delayed ACK."""
    if _QUICKACK is not None:
        try:
            sock.setsockopt(socket.IPPROTO_TCP, _QUICKACK, 1)
        except OSError:
            pass


def reset(sock: socket.socket) -> None:
    """Close with a TCP reset (SO_LINGER 0), as a vanished peer looks to the client."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    except OSError:
        pass
    try:
        sock.close()
    except OSError:
        pass


class Links:
    """Link faults of the UR ports, and the live connections to reset."""

    def __init__(self):
        self.lock = threading.Lock()
        self.silent_until = 0.0
        self.refuse_until = 0.0
        self.conns: set[socket.socket] = set()
        self.generation = 0          # bumped by every drop / end of silence: older connections end
        self.listeners: list["Listener"] = []

    def silent(self) -> bool:
        return time.monotonic() < self.silent_until

    def refusing(self) -> bool:
        return time.monotonic() < self.refuse_until

    def add(self, s: socket.socket) -> None:
        with self.lock:
            self.conns.add(s)

    def remove(self, s: socket.socket) -> None:
        with self.lock:
            self.conns.discard(s)

    def drop(self, seconds: float) -> None:
        with self.lock:
            self.refuse_until = time.monotonic() + seconds
            self.generation += 1
            conns, self.conns = list(self.conns), set()
        for lst in self.listeners:
            lst.close_listening()            # refused from now on, not from the listener's next wake-up
        for s in conns:
            reset(s)

    def go_silent(self, seconds: float) -> None:
        with self.lock:
            self.silent_until = time.monotonic() + seconds
            gen = self.generation

        def end() -> None:
            time.sleep(seconds)
            with self.lock:
                if self.generation != gen:
                    return
                self.generation += 1
                conns, self.conns = list(self.conns), set()
            for s in conns:
                reset(s)

        threading.Thread(target=end, name="silence-end", daemon=True).start()


class Listener:
    """A TCP listener on ``(host, port)`` handing each connection to ``handler`` in a thread;
    closed while the links refuse, reopened after."""

    def __init__(self, host: str, port: int, name: str, handler: Callable[[socket.socket], None],
                 links: Links | None, stop: threading.Event):
        self.host, self.port, self.name = host, port, name
        self.handler, self.links, self.stop = handler, links, stop
        self.sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._run, name=f"listen-{name}", daemon=True)

    def _open(self) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.host, self.port))
        s.listen(16)
        s.settimeout(0.1)
        return s

    def start(self) -> None:
        self.sock = self._open()
        if self.links is not None:
            self.links.listeners.append(self)
        self._thread.start()

    def close_listening(self) -> None:
        sock, self.sock = self.sock, None
        if sock is not None:
            sock.close()

    def _run(self) -> None:
        held: list[socket.socket] = []
        while not self.stop.is_set():
            if self.links is not None and self.links.refusing():
                self.close_listening()
                time.sleep(0.02)
                continue
            if self.sock is None:
                try:
                    self.sock = self._open()
                except OSError as e:
                    log.warning("%s: cannot listen again on %s:%d: %s", self.name, self.host, self.port, e)
                    time.sleep(0.1)
                    continue
            sock = self.sock
            if sock is None:
                continue
            try:
                conn, _ = sock.accept()
            except (socket.timeout, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self.links is not None:
                self.links.add(conn)
                if self.links.silent():
                    held.append(conn)       # accepted, never answered (reset at the end of the silence)
                    continue
            threading.Thread(target=self._serve, args=(conn,), name=f"{self.name}-conn", daemon=True).start()
        if self.sock is not None:
            self.sock.close()
        for c in held:
            reset(c)

    def _serve(self, conn: socket.socket) -> None:
        try:
            self.handler(conn)
        except OSError as e:
            log.debug("%s connection ended: %s", self.name, e)
        except Exception:  # a bug in a handler must not take the emulator down
            log.exception("%s connection handler failed", self.name)
        finally:
            if self.links is not None:
                self.links.remove(conn)
            try:
                conn.close()
            except OSError:
                pass


def chunks(conn: socket.socket, links: Links, stop: threading.Event, gen: int,
           timeout: Callable[[], float], size: int) -> Iterator[bytes]:
    """What arrives on ``conn``: each chunk read, ``b""`` for a wait of ``timeout()`` s
    that ended with nothing.  Ends when the peer closes, the emulator stops, or the link
    generation moves on from ``gen`` (a drop, the end of a silence); while the link is
    silent nothing is read."""
    while not stop.is_set() and links.generation == gen:
        if links.silent():
            time.sleep(0.01)
            continue
        r, _, _ = select.select([conn], [], [], timeout())
        if not r:
            yield b""
            continue
        chunk = conn.recv(size)
        if not chunk:
            return
        quickack(conn)
        yield chunk


class RTDEServer:
    """The RTDE protocol on one connection: version, setups, start/pause, data packages."""

    def __init__(self, ctrl: Controller, links: Links, stop: threading.Event, rate_hz: float,
                 snapshot: Callable[[], dict]):
        self.ctrl, self.links, self.stop, self.rate_hz = ctrl, links, stop, rate_hz
        self.snapshot = snapshot
        self._inputs_lock = threading.Lock()
        self._inputs_in_use: dict[str, tuple[int, int]] = {}   # input name -> (connection id, link generation)
        self._next_conn = 0
        self._watched: set[socket.socket] = set()   # connections whose inputs carry input_int_register_0

    def input_pending(self) -> bool:
        """A package for the watchdog's register has arrived and waits unread in a socket (the
        connection's thread has not run yet): for the controller it has arrived.  Never while
        the link is silent (a pulled cable: nothing that was sent arrives)."""
        if self.links.silent():
            return False
        with self._inputs_lock:
            socks = [c for c in self._watched if c.fileno() >= 0]
        if not socks:
            return False
        try:
            ready, _, _ = select.select(socks, [], [], 0)
        except (OSError, ValueError):
            return False
        return bool(ready)

    def handle(self, conn: socket.socket) -> None:
        with self._inputs_lock:
            self._next_conn += 1
            cid = self._next_conn
        log.info("RTDE connection %d from %s", cid, conn.getpeername())
        gen = self.links.generation
        buf = b""
        inputs: dict[int, w.Recipe] = {}
        output: w.Recipe | None = None
        period = 1.0 / self.rate_hz
        started = False
        next_send = time.monotonic()
        sent_snap: dict | None = None
        data = b""
        try:
            for chunk in chunks(conn, self.links, self.stop, gen,
                                lambda: max(0.0, next_send - time.monotonic()) if started and output else 0.1, 65536):
                buf += chunk
                while len(buf) >= 3:
                    size, kind = w.HEADER.unpack_from(buf)
                    if size < 3:
                        return
                    if len(buf) < size:
                        break
                    body, buf = buf[3:size], buf[size:]
                    reply = self._packet(cid, kind, body, inputs)
                    if kind == w.SETUP_INPUTS and any("input_int_register_0" in r.names for r in inputs.values()):
                        with self._inputs_lock:
                            self._watched.add(conn)
                    if kind == w.SETUP_OUTPUTS and reply is not None:
                        output, period = reply[1], reply[2]
                        reply, sent_snap = reply[0], None
                    elif kind == w.START:
                        started = True
                        next_send = time.monotonic()
                    elif kind == w.PAUSE:
                        started = False
                    if reply:
                        conn.sendall(reply)
                if started and output is not None and output.valid and time.monotonic() >= next_send:
                    snap = self.snapshot()
                    if snap is not sent_snap:     # packed once per snapshot (the control tick's)
                        sent_snap, data = snap, w.packet(w.DATA_PACKAGE, output.pack(snap))
                    conn.sendall(data)
                    next_send += period
                    if next_send < time.monotonic() - period:
                        next_send = time.monotonic() + period
        finally:
            with self._inputs_lock:
                self._watched.discard(conn)
                for n in [n for n, c in self._inputs_in_use.items() if c[0] == cid]:
                    del self._inputs_in_use[n]

    def _packet(self, cid: int, kind: int, body: bytes, inputs: dict[int, w.Recipe]):
        v = self.ctrl.version
        if kind == w.REQUEST_PROTOCOL_VERSION:
            ver = struct.unpack(">H", body[:2])[0] if len(body) >= 2 else 0
            return w.packet(kind, bytes([1 if ver in (1, 2) else 0]))
        if kind == w.GET_URCONTROL_VERSION:
            return w.packet(kind, struct.pack(">IIII", *v))
        if kind == w.SETUP_OUTPUTS:
            freq = struct.unpack(">d", body[:8])[0] if len(body) >= 8 else 0.0
            names = w.split_names(body[8:])
            recipe = w.Recipe(1, names, tuple(w.known(n, w.OUTPUTS, v) for n in names))
            hz = min(freq, self.rate_hz) if freq > 0 else self.rate_hz
            return (w.packet(kind, bytes([recipe.rid if recipe.valid else 0]) + recipe.reply_types().encode()),
                    recipe, 1.0 / hz)
        if kind == w.SETUP_INPUTS:
            names = w.split_names(body)
            types = tuple(w.known(n, w.INPUTS, v) for n in names)
            with self._inputs_lock:
                gen = self.links.generation      # registers of connections a drop or a silence ended are free
                in_use = {n for n in names if self._inputs_in_use.get(n, (cid, gen)) != (cid, gen)
                          and self._inputs_in_use[n][1] == gen}
                rid = len(inputs) + 1
                recipe = w.Recipe(rid, names, types)
                ok = recipe.valid and not in_use
                if ok:
                    for n in names:
                        self._inputs_in_use[n] = (cid, gen)
                    inputs[rid] = recipe
            return w.packet(kind, bytes([rid if ok else 0]) + recipe.reply_types(in_use).encode())
        if kind in (w.START, w.PAUSE):
            return w.packet(kind, b"\x01")
        if kind == w.DATA_PACKAGE and body:
            recipe = inputs.get(body[0])
            if recipe is not None:
                values = w.unpack_inputs(recipe, body[1:])
                if "input_int_register_0" in values:
                    self.ctrl.input_arrived(time.monotonic())   # arrived, whatever holds the lock now
                if values.get("input_int_register_0") == 255:
                    log.info("RTDE connection %d: stop script command", cid)
                with self.ctrl.lock:
                    self.ctrl.apply_inputs(values, time.monotonic())
            return None
        if kind == w.TEXT_MESSAGE:
            return None
        log.debug("RTDE packet type %d ignored", kind)
        return None


class DashboardServer:
    """The dashboard's line protocol: a greeting, then one reply line per command."""

    GREETING = "Connected: Universal Robots Dashboard Server"

    def __init__(self, ctrl: Controller, links: Links, stop: threading.Event, remote: bool = True):
        self.ctrl, self.links, self.stop, self.remote = ctrl, links, stop, remote

    def handle(self, conn: socket.socket) -> None:
        gen = self.links.generation
        conn.sendall((self.GREETING + "\n").encode())
        buf = b""
        for chunk in chunks(conn, self.links, self.stop, gen, lambda: 0.1, 4096):
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                cmd = line.decode(errors="replace").strip()
                reply = self.answer(cmd)
                conn.sendall((reply + "\n").encode())
                if cmd == "quit":
                    return

    def answer(self, cmd: str) -> str:
        c = self.ctrl
        low = cmd.lower()
        major, minor, bugfix, build = c.version
        version = f"{major}.{minor}.{bugfix}.{build or 12345}"
        safety = lambda: SAFETY_NAMES.get(c.safety_mode, c.safety_mode)  # noqa: E731
        replies: dict[str, Callable[[], str]] = {
            "polyscopeversion": lambda: f"URSoftware {version} (emulated)", "version": lambda: version,
            "get serial number": lambda: c.serial, "get robot model": lambda: "UR5",
            "is in remote control": lambda: "true" if self.remote else "false",
            "robotmode": lambda: f"Robotmode: {ROBOT_MODE_NAMES.get(c.robot_mode, c.robot_mode)}",
            "safetymode": lambda: f"Safetymode: {safety()}", "safetystatus": lambda: f"Safetystatus: {safety()}",
            "programstate": lambda: f"{'PLAYING' if c.program_running else 'STOPPED'} {c.last_program}",
            "running": lambda: f"Program running: {'true' if c.program_running else 'false'}",
            "get loaded program": lambda: "No program loaded",
            "stop": lambda: c.stop_program("dashboard stop") or "Stopped",
            "pause": lambda: "Pausing program", "play": lambda: "Failed to execute: play",
            "unlock protective stop": c.unlock_protective_stop, "power on": c.power_on, "power off": c.power_off,
            "brake release": c.brake_release, "close safety popup": lambda: "closing safety popup",
            "close popup": lambda: "closing popup", "restart safety": lambda: c.release_estop() and "Restarting safety",
            "quit": lambda: "Disconnected", "shutdown": lambda: "Shutting down",
            "clear operational mode": lambda: "Done",
        }
        with c.lock:
            if low in replies:
                return replies[low]()
            if low.startswith("load "):
                return f"File not found: {cmd[5:]}"
            if low.startswith("popup "):
                return "showing popup"
            if low.startswith("setuserrole") or low.startswith("set operational mode"):
                return "Done"
        return f"could not understand: '{cmd}'"


_END = re.compile(rb"^end[ \t\r]*$", re.M)


class ScriptServer:
    """Port 30003: programs in, nothing out.  A ``def ...:`` program is complete at its
    column-0 ``end``; a text without ``def`` runs once no more arrives for 50 ms."""

    def __init__(self, ctrl: Controller, links: Links, stop: threading.Event):
        self.ctrl, self.links, self.stop = ctrl, links, stop
        self.uploads = 0

    def handle(self, conn: socket.socket) -> None:
        buf = b""
        for chunk in chunks(conn, self.links, self.stop, self.links.generation, lambda: 0.05, 1 << 20):
            buf += chunk
            while buf.strip():
                text = buf = buf.lstrip()
                if text.startswith(b"def "):
                    m = _END.search(text)
                    if m is None:
                        break
                    prog, buf = text[:m.end()], text[m.end():]
                elif not chunk and buf.endswith(b"\n"):
                    prog, buf = buf, b""
                else:
                    break
                if not buf.strip():
                    buf = b""
                self.uploads += 1
                log.info("script upload %d (%d bytes) from %s", self.uploads, len(prog), conn.getpeername())
                with self.ctrl.lock:
                    self.ctrl.upload(prog.decode(errors="replace"), time.monotonic())
