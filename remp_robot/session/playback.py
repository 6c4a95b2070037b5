"""``replay --live``: a recorded session's own channels played to the live view.

Each channel of the file is advertised with the schema recorded in it (so an old
JSON-encoded session plays as it was written), all of them before the first message, so a
viewer can subscribe to what it shows before anything is sent.  Playing starts once a
viewer has subscribed (or after ``wait_viewer_s``, with nobody watching); the messages go
out in the order and at the pace they were recorded (gaps over :data:`MAX_GAP_S`
shortened), stamped with their recorded times.  It runs on its own thread while the
replay re-checks the session, and stops when the command does.
"""
from __future__ import annotations

import io
import logging
import threading
import time
from pathlib import Path
from typing import Iterator

import foxglove

log = logging.getLogger(__name__)

MAX_GAP_S = 1.0
SUBSCRIBE_GRACE_S = 0.5  # after the first subscription, for the viewer's others to come in


def _records(data: bytes) -> Iterator[object]:
    """The file's records in order; a cut-off file ends where it is cut."""
    from mcap.stream_reader import StreamReader

    try:
        yield from StreamReader(io.BytesIO(data)).records
    except Exception as e:  # noqa: BLE001 - a cut-off file: what is there
        log.info("the session file ends early: %s: %s", type(e).__name__, e)


class Playback:
    """Plays ``mcap``'s messages on ``context`` (whose sink is the live server)."""

    def __init__(self, context: foxglove.Context, mcap: Path, speed: float = 1.0, wait_viewer_s: float = 30.0):
        self.context, self.speed = context, float(speed)
        self.wait_viewer_s = float(wait_viewer_s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="remp-playback", daemon=True)
        self.channels, self.messages = self._read(Path(mcap).read_bytes())
        self.sent = 0
        self.watched: bool | None = None  # whether a viewer had subscribed when playing began

    @property
    def total(self) -> int:
        """The messages the file holds (on its channels)."""
        return len(self.messages)

    def __enter__(self) -> "Playback":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait(self, timeout_s: float) -> bool:
        """Until the whole session was played (True) or ``timeout_s`` passed."""
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _read(self, data: bytes) -> tuple[dict[int, foxglove.Channel], list[tuple[int, int, bytes]]]:
        """One pass over the file: a live channel for each of its channels (the first
        record of each id), and its messages ``(channel id, log time, data)`` in order."""
        from mcap.records import Channel, Message, Schema

        schemas: dict[int, Schema] = {}
        channels: dict[int, foxglove.Channel] = {}
        messages: list[tuple[int, int, bytes]] = []
        for rec in _records(data):
            if isinstance(rec, Message):
                if rec.channel_id in channels:
                    messages.append((rec.channel_id, rec.log_time, bytes(rec.data)))
            elif isinstance(rec, Schema):
                schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel) and rec.id not in channels:
                sch = schemas.get(rec.schema_id)
                schema = None if sch is None else foxglove.Schema(name=sch.name, encoding=sch.encoding,
                                                                  data=bytes(sch.data))
                channels[rec.id] = foxglove.Channel(rec.topic, schema=schema, message_encoding=rec.message_encoding,
                                                    context=self.context)
        return channels, messages

    def _wait_for_viewer(self) -> bool:
        """Until a viewer subscribed to any channel, bounded by ``wait_viewer_s``."""
        deadline = time.monotonic() + self.wait_viewer_s
        while not any(ch.has_sinks() for ch in self.channels.values()):
            if time.monotonic() >= deadline:
                return False
            if self._stop.wait(0.05):
                return False
        self._stop.wait(SUBSCRIBE_GRACE_S)
        return True

    def _run(self) -> None:
        self.watched = self._wait_for_viewer()
        if not self.watched and not self._stop.is_set():
            log.warning("live view: no viewer subscribed within %.0f s; playing the session anyway",
                        self.wait_viewer_s)
        last_t: int | None = None
        for channel_id, log_time, data in self.messages:
            if self._stop.is_set():
                return
            if last_t is not None and log_time > last_t:
                gap = min((log_time - last_t) / 1e9, MAX_GAP_S) / self.speed
                if self._stop.wait(gap):
                    return
            last_t = max(last_t or 0, log_time)
            self.channels[channel_id].log(data, log_time=log_time)
            self.sent += 1
