"""The operator's stop notices: what happened, what stopped the arm, the vacuum, and the
next step with its exact command, from the drivers' own messages (as they word them)."""
from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from remp_robot.backends.commands import Status
from remp_robot.cli.stops import error_notice, interrupt_notice, notice
from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive

WHERE = "o1: robot at 127.0.0.27"
WATCHDOG = "no stop could be sent; the controller's RTDE watchdog stops the arm 0.5 s after the last packet"


@dataclass
class Report:
    status: Status
    message: str

    @property
    def ok(self) -> bool:
        return self.status is Status.OK


@dataclass
class Step:
    index: int
    action: Action
    report: Report


@dataclass
class Result:
    stopped: str
    steps: list = field(default_factory=list)


def _failed(status: Status, message: str, k: int = 2, prim: Primitive = Primitive.PUSH) -> Result:
    action = Action("o1", prim, np.zeros((2, 3)))
    return Result(f"action {k} failed: {message}", [Step(k, action, Report(status, message))])


API_WORDS = ("RTDE", "moveL", "moveJ", "connect()", "stopL", "ur-rtde", "Traceback", "safety mode")

CASES = {
    "protective stop": (_failed(Status.PROTECTIVE_STOP, f"{WHERE}: protective stop (safety mode 3): check for a "
                                "collision, then unlock it on the pendant; arm stopped, vacuum left on, still "
                                "holding the object"),
                        "protective stop during action 2 (o1 push)", "the safety system",
                        "the vacuum is on, holding the object", "unlock the protective stop on the pendant"),
    "e-stop": (_failed(Status.EMERGENCY_STOP, f"{WHERE}: emergency stop (safety mode 7): release the e-stop and "
                       "restart the arm on the pendant; the controller stopped the arm, vacuum left as it was",
                       prim=Primitive.PICK_PLACE),
               "emergency stop during action 2 (o1 pick-place)", "the safety system",
               "the vacuum was left as it was", "release the e-stop, then on the pendant power the arm on"),
    "cable pull": (_failed(Status.CONNECTION_LOST, f"{WHERE}: the connection was lost during the move (no RTDE "
                           f"data for 2.6 s: a pulled cable or a controller gone); {WATCHDOG}, vacuum left on, still "
                           "holding the object"),
                   "the link to the arm's controller was lost", "the controller's watchdog stopped the arm after 0.5 s",
                   "the vacuum is on, holding the object", "check the network cable"),
    "lost link": (_failed(Status.CONNECTION_LOST, f"{WHERE}: the connection was lost during the moveL (reset by "
                          "peer); no stop could be sent: the arm may finish its move, vacuum left as it was"),
                  "the link to the arm's controller was lost", "no stop could reach the arm",
                  "the vacuum was left as it was", "check the network cable"),
    "controller restart": (_failed(Status.STOPPED, f"{WHERE}: the control script stopped on the controller during "
                                   "the moveL (its RTDE watchdog missed a packet, or a runtime error); the controller "
                                   "stopped the arm, vacuum left as it was"),
                           "control program stopped on the controller", "the controller stopped the arm",
                           "the vacuum was left as it was", "look at the pendant"),
    "vacuum loss": (Result("o1 could not be gripped: 3 failed grips in a row, the last at action 4: "
                           f"{WHERE}: moveL stopped: grip lost; arm stopped, vacuum left as it was"),
                    "o1 could not be gripped", "remp-robot stopped the arm", "the vacuum", "check the cups"),
    "fence": (_failed(Status.FENCE, "o1: refused by the safety fence: TCP z 0.9 m above the fence top 0.8 m; "
                      "nothing was sent"),
              "a move outside the safety fence was refused", "nothing moved", "the vacuum was left as it was",
              "remp-robot cell check"),
    "camera loss": (Result("RealSense 123: no frame within 10 s (Frame didn't arrive within 10000)"),
                    "the camera sent no picture", "the arm was not moving", "nothing is held",
                    "check the camera's USB cable"),
    "survey stop": (Result("survey move: protective_stop: robot at 127.0.0.27: protective stop (safety mode 3): "
                           "check for a collision, then unlock it on the pendant; arm stopped, vacuum left as it was"),
                    "protective stop on the way to the survey pose", "the safety system",
                    "the vacuum was left as it was", "unlock the protective stop"),
}


@pytest.mark.parametrize("name", CASES)
def test_each_fault_says_what_happened_what_stopped_the_arm_the_vacuum_and_the_next_command(name, tmp_path):
    result, what, by, vacuum, todo = CASES[name]
    session = tmp_path / "my runs" / "s1"
    note = notice(result, session, yes=True)
    assert note is not None
    assert what in note.what and by in note.stopped_by and vacuum in note.vacuum and todo in note.next_step
    lines = note.lines()
    assert len(lines) == 2 and not any(w in line for line in lines for w in API_WORDS), lines
    # the command is printed exactly, quoted for a shell, and is the resume of this session
    assert lines[1].endswith(f"`{note.command}`.")
    assert shlex.split(note.command) == ["remp-robot", "run", "--resume", str(session), "--yes"]


def test_a_run_that_ended_without_a_fault_has_no_notice():
    assert notice(Result("not at goal after 20 actions"), Path("s1")) is None
    assert notice(Result("the planner found no action from the observed state"), Path("s1")) is None


def test_without_a_session_the_next_step_says_that_it_cannot_be_resumed():
    note = error_notice("RealSense 1: no frame within 2 s (timeout)", None)
    assert note.command is None and "cannot be resumed" in note.next_step
    note = interrupt_notice("SIGTERM", Path("s1"))
    assert "SIGTERM" in note.what and note.command == "remp-robot run --resume s1"


def test_a_fence_refusal_is_fixed_in_the_settings_so_the_next_step_starts_the_run_afresh(tmp_path):
    from remp_robot.cli.loop_cmds import rerun_command

    argv = ["run", "--backend", "ur", "--cell", "lab", "--goal", "my goal.png", "--record", "s1", "--yes"]
    rerun = rerun_command(argv)
    assert shlex.split(rerun) == ["remp-robot", "run", "--backend", "ur", "--cell", "lab", "--goal", "my goal.png",
                                  "--yes"]
    result = CASES["fence"][0]
    note = notice(result, tmp_path / "s1", True, rerun)
    assert note.command == rerun and "a resume keeps the old settings" in note.next_step
    assert note.lines()[1].endswith(f"`{rerun}`.")
    survey = notice(Result("survey move: fence: o1: refused by the safety fence: TCP z 0.9 m; nothing was sent"),
                    tmp_path / "s1", True, rerun)
    assert "on the way to the survey pose" in survey.what and survey.command == rerun
