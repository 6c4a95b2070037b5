"""What an operator reads when a run stops: what happened, what stopped the arm, the
vacuum's state, and the next step with its exact command.

The drivers' own messages (``backends/ur/arm.py``, ``backends/safety.py``, the camera's)
are detailed and name their interfaces; they go to the log (``-v``) and the session.
:func:`notice` reads the failed step's status and those messages' fixed phrases (listed
here, next to what they mean) and says the same in two plain lines.
"""
from __future__ import annotations

import logging
import re
import shlex
from dataclasses import asdict, dataclass
from pathlib import Path

from remp_robot.backends.commands import Status

log = logging.getLogger(__name__)

# Phrases of the drivers' messages, and what each says about the arm and the vacuum.
WATCHDOG_STOP = "watchdog stops the arm"          # arm.py: no stop sent, the controller's watchdog stops it
NO_STOP_SENT = "no stop could be sent"            # arm.py: the link was gone before a stop could go out
CONTROLLER_STOPPED = "the controller stopped the arm"
SCRIPT_ENDED = "control script stopped on the controller"
DRIVER_STOPPED = "arm stopped"                    # arm.py: stopL/stopJ sent by the driver
HOLDING = "still holding the object"
GRIP_LOST_WORDS = "grip lost"
VACUUM_UNREAD = "could not be read"
NO_FRAME = "no frame within"                      # the RealSense / frame server bound
CAMERA_WORDS = ("realsense", "camera", "frame server", NO_FRAME)


@dataclass(frozen=True)
class StopNotice:
    """The operator's message about a stop, in its parts."""

    what: str          # what happened
    stopped_by: str    # what stopped the arm (or that nothing had to)
    vacuum: str        # the vacuum's state now
    next_step: str     # what to do, ending with the exact command
    command: str | None = None   # that command alone (None when the run cannot be resumed)

    def lines(self) -> list[str]:
        return [f"Stopped: {self.what}; {self.stopped_by}; {self.vacuum}.", f"Next: {self.next_step}."]

    def text(self) -> str:
        return "\n".join(self.lines())

    def to_json(self) -> dict:
        return asdict(self)


def resume_command(session: Path | None, yes: bool = False) -> str | None:
    """``remp-robot run --resume SESSION`` (with ``--yes`` when the run had it)."""
    if session is None:
        return None
    return f"remp-robot run --resume {shlex.quote(str(session))}" + (" --yes" if yes else "")


def _then(before: str, command: str | None) -> str:
    if command is None:
        return f"{before}, then start the run again (it was not recorded, so it cannot be resumed)"
    return f"{before}, then `{command}`"


def _vacuum(detail: str) -> str:
    d = detail.lower()
    if VACUUM_UNREAD in d:
        return "the vacuum's state could not be read (it was left as it was)"
    if HOLDING in d:
        return "the vacuum is on, holding the object"
    if GRIP_LOST_WORDS in d:
        return "the vacuum is on but holds nothing (the grip was lost)"
    return "the vacuum was left as it was"


def _watchdog_s(detail: str) -> str:
    m = re.search(r"watchdog stops the arm ([0-9.]+) s", detail)
    return f" after {m.group(1)} s without word from remp-robot" if m else ""


def _arm_parts(status: Status, detail: str) -> tuple[str, str, str]:
    """(what happened, what stopped the arm, what to do before resuming) for a failed command."""
    d = detail.lower()
    if status is Status.PROTECTIVE_STOP:
        return ("protective stop", "the safety system stopped the arm",
                "find what the arm hit or what tripped the stop, then unlock the protective stop on the pendant")
    if status is Status.EMERGENCY_STOP:
        return ("emergency stop", "the safety system stopped the arm",
                "release the e-stop, then on the pendant power the arm on and release the brakes")
    if status is Status.CONNECTION_LOST:
        if WATCHDOG_STOP in d:
            by = f"the controller's watchdog stopped the arm{_watchdog_s(detail)}"
        elif NO_STOP_SENT in d:
            by = "no stop could reach the arm: it may have finished its move"
        elif CONTROLLER_STOPPED in d:
            by = "the controller stopped the arm"
        else:
            by = "remp-robot stopped the arm"
        return ("the link to the arm's controller was lost (a network cable, or the controller restarted)", by,
                "check the network cable and that the controller is on; after a restart power the arm on and "
                "release the brakes on the pendant")
    if status is Status.STOPPED and SCRIPT_ENDED in d:
        return ("the arm's control program stopped on the controller (its watchdog missed remp-robot, or it "
                "was restarted)", "the controller stopped the arm",
                "look at the pendant for its message and clear it")
    if status is Status.FENCE:
        return ("a move outside the safety fence was refused", "nothing moved: remp-robot refused the move before "
                "sending it", "check the calibration with `remp-robot cell check` and the fence settings "
                "(cell.fence_margin_m, fence.*)")
    if status is Status.TIMEOUT:
        return ("a move did not finish in time", "remp-robot stopped the arm",
                "look at the arm and the pendant for what held it")
    if status in (Status.GRIP_LOST, Status.NO_GRIP):
        return ("the vacuum lost the object" if status is Status.GRIP_LOST else "the object could not be gripped",
                "remp-robot stopped the arm", "check the cups and the vacuum hoses, and put a fallen object back "
                "on the table by hand")
    if status is Status.COLLISION:
        return ("the arm touched something", "the safety system stopped the arm",
                "clear what it touched, then unlock on the pendant")
    by = ("remp-robot stopped the arm" if DRIVER_STOPPED in d else
          "the controller stopped the arm" if CONTROLLER_STOPPED in d else "the arm was stopped")
    return (f"a move ended with {status.value.replace('_', ' ')}", by, "look at the arm and the pendant")


def _settings_fault(status: Status, before: str, cmd: str | None, rerun: str | None) -> tuple[str, str | None]:
    """A fence refusal is fixed in the settings, which a resume does not read again (it
    keeps the stopped run's): the next step is the run started afresh, when known."""
    if status is Status.FENCE and rerun is not None:
        return f"{before} in the cell profile, then start the run again (a resume keeps the old settings): " \
               f"`{rerun}`", rerun
    return _then(before, cmd), cmd


def notice(result, session: Path | None, yes: bool = False, rerun: str | None = None) -> StopNotice | None:
    """The notice for a loop result that ended by a fault (None when it ended otherwise:
    at goal, out of actions, nothing to plan).  ``rerun``: the command that starts the
    run afresh (after a fault of the settings)."""
    cmd = resume_command(session, yes)
    steps = getattr(result, "steps", []) or []
    stopped = getattr(result, "stopped", "") or ""
    last = steps[-1] if steps else None
    report = getattr(last, "report", None) if last is not None else None
    if report is not None and not report.ok and stopped.startswith(f"action {last.index} failed"):
        action = last.action
        what, by, before = _arm_parts(report.status, report.message or "")
        where = f" during action {last.index} ({action.object_id} {action.primitive.value.replace('_', '-')})"
        log.info("the stop in the driver's words: %s", report.message)
        step, command = _settings_fault(report.status, before, cmd, rerun)
        return StopNotice(what + where, by, _vacuum(report.message or ""), step, command)
    if "could not be gripped" in stopped:
        log.info("the stop in the loop's words: %s", stopped)
        name = stopped.split(" could not be gripped")[0]
        return StopNotice(f"{name} could not be gripped, several times in a row", "remp-robot stopped the arm",
                          _vacuum(stopped), _then("check the cups, the vacuum and the object's top face", cmd), cmd)
    return error_notice(stopped, session, yes, rerun) if _is_fault(stopped) else None


def _is_fault(text: str) -> bool:
    t = text.lower()
    return t.startswith("survey move:") or any(w in t for w in CAMERA_WORDS)


def error_notice(text: str, session: Path | None, yes: bool = False, rerun: str | None = None) -> StopNotice:
    """The notice for a run ended by a device error outside a move (the camera, the
    survey move, a part that could not be reached)."""
    cmd = resume_command(session, yes)
    log.info("the stop in the driver's words: %s", text)
    t = text.lower()
    m = re.match(r"survey move: ([a-z_]+): (.*)", text)
    if m and m.group(1) in Status._value2member_map_:
        status = Status(m.group(1))
        what, by, before = _arm_parts(status, m.group(2))
        step, command = _settings_fault(status, before, cmd, rerun)
        return StopNotice(what + " on the way to the survey pose", by, _vacuum(m.group(2)), step, command)
    if any(w in t for w in CAMERA_WORDS):
        return StopNotice("the camera sent no picture", "the arm was not moving (the camera looks between actions)",
                          "nothing is held", _then("check the camera's USB cable (or its frame server)", cmd), cmd)
    return StopNotice(text.split(": ")[-1] if ": " in text else text, "the arm was not moving",
                      "the vacuum was left as it was", _then("fix the cause", cmd), cmd)


def interrupt_notice(by: str, session: Path | None, yes: bool = False) -> StopNotice:
    """The notice for Ctrl-C, SIGTERM or SIGHUP."""
    cmd = resume_command(session, yes)
    return StopNotice(f"the run was stopped by {by}", "remp-robot stopped the arm where it was",
                      "the vacuum was left as it was",
                      _then("when ready", cmd), cmd)
