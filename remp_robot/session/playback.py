"""``replay --live``: a recorded session's own channels played to the live view.

Each channel of the file is advertised with the schema recorded in it (so an old
JSON-encoded session plays as it was written) and its messages are sent in the order and
at the pace they were recorded (gaps over :data:`MAX_GAP_S` shortened), stamped with their
recorded times.  It runs on its own thread while the replay re-checks the session, and
stops when the command does.
"""
from __future__ import annotations

import io
import logging
import threading
import time
from pathlib import Path

import foxglove

log = logging.getLogger(__name__)

MAX_GAP_S = 1.0


class Playback:
    def __init__(self, context: foxglove.Context, mcap: Path, speed: float = 1.0):
        self.context, self.data, self.speed = context, Path(mcap).read_bytes(), float(speed)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="remp-playback", daemon=True)
        self.sent = 0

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

    def _run(self) -> None:
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, Schema] = {}
        channels: dict[int, foxglove.Channel] = {}
        last_t: int | None = None
        try:
            for rec in StreamReader(io.BytesIO(self.data)).records:
                if self._stop.is_set():
                    return
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    sch = schemas.get(rec.schema_id)
                    schema = None if sch is None else foxglove.Schema(name=sch.name, encoding=sch.encoding,
                                                                      data=bytes(sch.data))
                    channels[rec.id] = foxglove.Channel(rec.topic, schema=schema,
                                                        message_encoding=rec.message_encoding, context=self.context)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    if last_t is not None and rec.log_time > last_t:
                        gap = min((rec.log_time - last_t) / 1e9, MAX_GAP_S) / self.speed
                        if self._stop.wait(gap):
                            return
                    last_t = max(last_t or 0, rec.log_time)
                    channels[rec.channel_id].log(bytes(rec.data), log_time=rec.log_time)
                    self.sent += 1
        except Exception as e:  # noqa: BLE001 - a cut-off file: play what is there
            log.info("playback ends: %s: %s", type(e).__name__, e)
