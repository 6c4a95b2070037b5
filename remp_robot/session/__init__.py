"""Sessions (issue 7): every loop run recorded to MCAP, read back, replayed offline, reported.

- :mod:`.recorder`: :class:`SessionRecorder`, the loop's ``on_step`` callback; crash-safe
  (every completed step is on disk before the next one starts).
- :mod:`.reader`: :func:`read_session`, tolerant of a truncated end.
- :mod:`.replay`: :func:`replay_session`, perception and planning again on the recorded frames.
- :mod:`.report`: :func:`write_report`, an HTML page with pictures (drawn by :mod:`.draw`).
- :mod:`.resume`: :func:`resume_inputs`, what ``run --resume SESSION`` takes from a stopped run.
- :mod:`.feed`: :class:`SessionFeed`, the one home of the channels (a foxglove-sdk context)
  that the session file and the ``--live`` WebSocket server both take their messages from.
- :mod:`.view3d`: the Foxglove messages (images, transforms, the 3-D scene, log lines);
  :mod:`.arm`: the URDF and the arm's frames from its joints; :mod:`.truthview`: ``sim``
  and ``emulate serve`` live; :mod:`.playback`: ``replay --live``; :mod:`.layout`: the
  shipped Foxglove layout.  See ``docs/live-view.md``.

The layout of a session folder and of its MCAP file is described in ``docs/sessions.md``.
"""
from remp_robot.errors import InputError

SESSION_FORMAT = "remp-session/1"
MCAP_NAME = "session.mcap"
INDEX_NAME = "session.json"


class SessionFormatError(InputError):
    """A session folder or MCAP file cannot be read (missing, not MCAP, nothing readable)."""


__all__ = ["INDEX_NAME", "MCAP_NAME", "SESSION_FORMAT", "SessionFormatError"]
