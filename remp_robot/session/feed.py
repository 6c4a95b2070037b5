"""The one home of a run's Foxglove channels: the session file and the live view both
take their messages from here.

A :class:`SessionFeed` owns a ``foxglove.Context`` with every channel of
:data:`~remp_robot.session.schemas.TOPICS` made up front (a viewer that connects
before the first look sees them all).  Its sinks are the session's MCAP writer
(:meth:`SessionFeed.open_mcap`, used by the recorder) and, with ``--live``, the SDK's
Foxglove WebSocket server (:meth:`SessionFeed.serve`).  One :meth:`~SessionFeed.log`
goes to both: the file gets every message; the server queues it per connected client
and drops the oldest when a client is slow (``message_backlog_size``), so a slow or
absent viewer never holds the loop up.  The stream carries no control: the server
advertises no capability that lets a client publish, call services or set parameters.
"""
from __future__ import annotations

import contextlib
import ipaddress
import logging
import time
from dataclasses import dataclass
from typing import Any, Iterator

import foxglove
import foxglove.channels
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from remp_robot import __version__
from remp_robot.errors import InputError
from remp_robot.session.schemas import REMP, TOPICS, validate_message

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_LIVE = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
BACKLOG = 256  # messages queued per viewer before the oldest is dropped


@dataclass(frozen=True)
class LiveAddress:
    host: str
    port: int

    @property
    def loopback(self) -> bool:
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return self.host == "localhost"

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_live(text: str | None) -> LiveAddress | None:
    """``HOST:PORT``, ``:PORT``, ``PORT`` or ``HOST`` (default 127.0.0.1:8765); None: no live view."""
    if text is None:
        return None
    text = text.strip() or DEFAULT_LIVE
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = (DEFAULT_HOST, text) if text.isdigit() else (text, str(DEFAULT_PORT))
    host = host.strip("[]") or DEFAULT_HOST
    try:
        p = int(port)
    except ValueError:
        raise InputError(f"--live {text}: the port must be a number (HOST:PORT, e.g. {DEFAULT_LIVE})") from None
    if not 0 <= p <= 65535:
        raise InputError(f"--live {text}: the port must be 0..65535")
    return LiveAddress(host, p)


def _sdk_channel(topic: str, schema: str, context: foxglove.Context):
    if schema.startswith("remp."):
        return foxglove.Channel(topic, schema=REMP[schema], message_encoding="json", context=context)
    cls = getattr(foxglove.channels, schema.split(".", 1)[1] + "Channel")
    return cls(topic, context=context)


def write_options() -> MCAPWriteOptions:
    """Chunked, zstd: the recorder flushes the chunk after each step (so a completed step
    is on disk), and images compress well (depth is a raw 16-bit image)."""
    return MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="", chunk_size=4 << 20)


class LiveServer:
    """The SDK's Foxglove WebSocket server on a feed's context; :meth:`stop` ends it."""

    def __init__(self, feed: "SessionFeed", address: LiveAddress, name: str = "remp-robot"):
        self.address = address
        try:
            self._server = foxglove.start_server(name=f"{name} (remp-robot {__version__})", host=address.host,
                                                 port=address.port, context=feed.context, capabilities=[],
                                                 message_backlog_size=BACKLOG)
        except Exception as e:  # noqa: BLE001 - the SDK raises its own error type for a busy port
            raise InputError(f"--live {address}: cannot serve there ({e}); pick another port, e.g. "
                             f"--live {address.host}:0 for any free one") from None
        self.port = int(self._server.port)
        log.info("live view: ws://%s:%d (Foxglove: Open connection > Foxglove WebSocket)", address.host, self.port)

    @property
    def url(self) -> str:
        host = f"[{self.address.host}]" if ":" in self.address.host else self.address.host
        return f"ws://{host}:{self.port}"

    def stop(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None


class SessionFeed:
    """Every channel of a session on one SDK context (see the module's docstring)."""

    def __init__(self, channels: bool = True) -> None:
        """``channels`` False: none made (a playback advertises the recorded file's own)."""
        self.context = foxglove.Context()
        self._channels: dict[str, Any] = {t: _sdk_channel(t, s, self.context) for t, s in TOPICS.items()} \
            if channels else {}
        self.server: LiveServer | None = None

    def open_mcap(self, path):
        """The session's MCAP writer on a new file at ``path`` (a sink of this feed)."""
        return foxglove.open_mcap(path, allow_overwrite=True, context=self.context, writer_options=write_options())

    def serve(self, address: LiveAddress, name: str = "remp-robot") -> LiveServer:
        self.server = LiveServer(self, address, name)
        return self.server

    def log(self, topic: str, msg: Any, t_ns: int | None = None) -> None:
        """Send ``msg`` (an SDK message object, or for ``remp.*`` a JSON-able dict, checked
        against its model) to every sink, stamped ``t_ns`` (now when None)."""
        t_ns = time.time_ns() if t_ns is None else int(t_ns)
        if isinstance(msg, dict):
            validate_message(topic, msg)  # the schema stored in the file is the one the data follows
        self._channels[topic].log(msg, log_time=t_ns)

    def close(self) -> None:
        """Stop the live view (the MCAP writer is its owner's to close)."""
        if self.server is not None:
            self.server.stop()
            self.server = None


class FeedLogHandler(logging.Handler):
    """Each log record (the lines a command prints on stderr come through logging or
    :meth:`SessionRecorder.print_line`) as a ``foxglove.Log`` on ``/log``."""

    def __init__(self, feed: SessionFeed, level: int = logging.INFO):
        super().__init__(level)
        self.feed = feed
        self.busy_s = 0.0  # wall time spent sending lines (on the threads that logged them)

    def emit(self, record: logging.LogRecord) -> None:
        from remp_robot.session.view3d import log_line

        tic = time.perf_counter()
        try:
            self.feed.log("/log", log_line(record.getMessage(), int(record.created * 1e9), level=record.levelname,
                                           name=record.name, file=record.pathname, line=record.lineno))
        except Exception:  # noqa: BLE001 - a log line must never break the run
            self.handleError(record)
        finally:
            self.busy_s += time.perf_counter() - tic


@contextlib.contextmanager
def live_feed(live: str | None, name: str = "remp-robot", announce=None, channels: bool = True
              ) -> Iterator[SessionFeed]:
    """A feed for a command, serving it with ``--live`` (``live``: ``HOST:PORT`` or None);
    the server stops when the block ends, on an exception or Ctrl-C too.  ``announce``:
    called with the viewer's URL and whether it is loopback-only."""
    address = parse_live(live)
    feed = SessionFeed(channels)
    try:
        if address is not None:
            server = feed.serve(address, name)
            if announce is not None:
                announce(server.url, address.loopback)
        yield feed
    finally:
        feed.close()


def live_default(argv: list[str]) -> list[str]:
    """``--live`` given without a value (the last word, or another option after it) gets
    the default address, so that ``--live [HOST:PORT]`` reads as the docs say."""
    out = list(argv)
    for i, a in enumerate(out):
        if a == "--live" and (i + 1 == len(out) or out[i + 1].startswith("-")):
            out[i] = f"--live={DEFAULT_LIVE}"
    return out
