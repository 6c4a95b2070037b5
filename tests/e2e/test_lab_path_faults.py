"""Faults on the emulated lab cell, each through the real CLI: exit code, message, session.

`run --backend ur` against `emulate serve`; the fault is injected by `emulate fault` at a
moment read from the emulator's own state (the arm in a push, in any linear move ...)."""
from __future__ import annotations

import json
import signal
import socket
import subprocess
import time

import pytest

pytest.importorskip("rtde_control")
pytest.importorskip("pyrealsense2")

from remp_robot.backends.commands import VacuumCommand  # noqa: E402
from remp_robot.backends.ur.vgc10 import VGC10Gripper  # noqa: E402
from remp_robot.config import GripperConfig, VGC10Config  # noqa: E402
from remp_robot.session.reader import read_session  # noqa: E402
from tests.e2e.test_lab_path import RUN_ARGS, WATCHDOG_2HZ, goal_photo, lab_case  # noqa: E402
from tests.emulator.support import CLI, Emulator  # noqa: E402

pytestmark = pytest.mark.slow  # each fault runs a case on the emulated cell in real time: started first when run in parallel

PUSH_SPEED = 0.05     # robot_time.push_speed_m_s: a linear move at this speed is the drag of a push


@pytest.fixture
def emulator(tmp_path):
    started = []

    def start(scene, *args):
        e = Emulator(scene, tmp_path, args=("--rate", "125", *args))   # 125 Hz: less CPU on CI
        started.append(e)
        return e.start()

    yield start
    for e in started:
        e.stop()


class Run:
    """`remp-robot run --backend ur ... --yes` in the background, always ended."""

    def __init__(self, emu, goal, session, *extra, cmd: list[str] | None = None):
        self.cmd = cmd or CLI + ["run", "--backend", "ur", "--config", str(emu.config), "--goal", str(goal), "--yes",
                                 "--push-rule", "height", "--record", str(session), *RUN_ARGS, *extra]
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def finish(self, timeout_s: float) -> tuple[int, str]:
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate(timeout=10)
            raise AssertionError(f"run did not end within {timeout_s} s: {err[-2000:]}")
        return self.proc.returncode, out + err

    def wait_for(self, emu, pred, timeout_s: float, what: str) -> dict:
        """The emulator's state once ``pred`` holds; fails at once if the run ended first."""
        deadline = time.monotonic() + timeout_s
        while True:
            st = emu.state()
            if pred(st):
                return st
            if self.proc.poll() is not None:
                code, text = self.finish(10)
                raise AssertionError(f"the run ended ({code}) before {what}: {text[-3000:]}")
            if time.monotonic() > deadline:
                raise AssertionError(f"{what} not within {timeout_s} s; last state {st}")
            time.sleep(0.03)

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate(timeout=10)


@pytest.fixture
def runs():
    started = []

    def start(*a, **kw):
        r = Run(*a, **kw)
        started.append(r)
        return r

    yield start
    for r in started:
        r.kill()


def dashboard(host: str, command: str) -> str:
    with socket.create_connection((host, 29999), timeout=3) as s:
        f = s.makefile("rwb")
        f.readline()
        f.write(command.encode() + b"\n")
        f.flush()
        return f.readline().decode().strip()


def notice_of(text: str) -> tuple[str, str]:
    """The run's two-line stop notice (``Stopped: ...`` / ``Next: ...``); no driver words in it."""
    lines = text.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith("Stopped: "))
    stopped, nxt = lines[i], lines[i + 1]
    assert nxt.startswith("Next: ") and not any(w in stopped + nxt for w in ("RTDE", "moveL", "connect()")), lines
    return stopped, nxt


def printed_command(nxt: str) -> list[str]:
    """The command the notice prints (between backticks), as the CLI of the tests runs it."""
    import shlex

    cmd = shlex.split(nxt.rsplit("`", 2)[1])
    assert cmd[0] == "remp-robot"
    return CLI + cmd[1:]


def in_push(st) -> bool:
    m = st["motion"]
    return m is not None and m["kind"] == "moveL" and abs(m["speed"] - PUSH_SPEED) < 1e-6


def test_protective_stop_mid_push_then_resume_goes_on(emulator, runs, tmp_path):
    scene = lab_case(tmp_path, push=True)
    emu = emulator(scene, "--unlock-delay", "1")
    goal = goal_photo(scene, tmp_path)
    s1 = tmp_path / "s1"
    run = runs(emu, goal, s1)
    run.wait_for(emu, in_push, 240, "the arm dragging the push object")
    emu.fault("pstop")
    code, text = run.finish(60)
    assert code == 1, text[-2000:]
    stopped, nxt = notice_of(text)
    assert "protective stop during action" in stopped and "the safety system stopped the arm" in stopped
    assert "the vacuum is on, holding the object" in stopped, stopped
    assert "unlock the protective stop on the pendant" in nxt and f"--resume {s1} --yes" in nxt, nxt
    st = emu.state()
    assert st["safety_mode"] == "protective_stop" and not st["program_running"] and st["motion"] is None
    assert max(st["vacuum_pct"].values()) > 40 and st["held"] == "b"    # the drag's grip kept, as said
    session = read_session(s1)
    assert session.outcome in ("failed", "stopped") and session.steps
    done = len(session.steps)
    assert session.steps[-1].action.status == "protective_stop"        # the stopped step is in the session
    # the session's goal, config and seed, with no --goal or --config: the command as printed
    resume = printed_command(nxt) + ["--json"]
    # not unlocked yet: refused with what to do, nothing moves, no session started
    code, text = runs(emu, None, None, cmd=resume).finish(60)
    assert code == 2 and "protective stop" in text and "unlock it on the pendant" in text, text[-2000:]
    assert not (tmp_path / "s1-resume").exists()
    time.sleep(1.0)
    assert dashboard(emu.host, "unlock protective stop") == "Protective stop releasing"
    # the operator lets go of the object where it stands (the run lifts the tool first)
    with VGC10Gripper(VGC10Config(host=emu.host, port=5020), GripperConfig()) as g:
        assert g.command(VacuumCommand(False)).ok
    r = runs(emu, None, None, cmd=resume)
    out, err = r.proc.communicate(timeout=400)
    assert r.proc.returncode == 0, (out + err)[-3000:]     # stdout: the JSON with why it stopped
    assert json.loads(out)["session"] == str(tmp_path / "s1-resume")
    assert emu.state()["success"]
    again = read_session(tmp_path / "s1-resume")
    assert again.outcome == "success" and again.start.meta["resumed_from"] == str(s1.resolve())
    assert again.config.loop.planner == "hbfs" and again.config.ur.watchdog_hz == 1   # the session's settings
    assert len(read_session(s1).steps) == done                                       # s1 left as it was


def test_cable_pull_during_a_move_the_watchdog_stops_the_arm(emulator, runs, tmp_path):
    scene = lab_case(tmp_path, push=True)
    emu = emulator(scene)
    goal = goal_photo(scene, tmp_path)
    run = runs(emu, goal, tmp_path / "s1", *WATCHDOG_2HZ)    # 0.5 s without input stops the script
    run.wait_for(emu, lambda s: s["motion"] is not None and s["motion"]["kind"] == "moveL"
                 and s["watchdog_hz"] > 0, 240, "a watched linear move")
    emu.fault("silent", 8.0)
    t0 = time.monotonic()
    st = emu.wait_for(lambda s: not s["program_running"], 2.0, "the controller's watchdog stop")
    assert time.monotonic() - t0 < 1.0 and any("RTDE watchdog" in e for e in st["events"])
    code, text = run.finish(60)
    assert code == 1, text[-2000:]
    stopped, nxt = notice_of(text)
    assert "link to the arm's controller was lost" in stopped and "the controller's watchdog stopped the arm" in stopped
    assert "vacuum" in stopped and "check the network cable" in nxt and "--resume" in nxt, (stopped, nxt)
    assert "remp-robot stopped the arm" not in text            # no stop is claimed that was not sent
    session = read_session(tmp_path / "s1")      # closed, with the reason
    assert session.outcome in ("failed", "stopped") and "no stop could be sent" in session.summary.model_dump_json()
    assert "no stop could be sent" in (tmp_path / "s1" / "run.log").read_text()   # the driver's words, kept


def moving_in_action(st) -> bool:
    """The arm in a linear move (the survey is a joint move): an action is being executed."""
    return st["motion"] is not None and st["motion"]["kind"] == "moveL"


def in_first_action(emulator, runs, tmp_path):
    """The lab case served, its goal photo, and a run (session ``s1``) whose arm is in its
    first action: ``(emulator, goal photo, run)``."""
    scene = lab_case(tmp_path)
    emu = emulator(scene)
    goal = goal_photo(scene, tmp_path)
    run = runs(emu, goal, tmp_path / "s1")
    run.wait_for(emu, moving_in_action, 240, "the first action")
    return emu, goal, run


def test_vacuum_leak_while_carrying_is_detected_and_replanned(emulator, runs, tmp_path):
    scene = lab_case(tmp_path)
    emu = emulator(scene)
    goal = goal_photo(scene, tmp_path)
    run = runs(emu, goal, tmp_path / "s1")
    st = run.wait_for(emu, lambda s: s["held"] is not None and moving_in_action(s), 240, "an object carried")
    held = st["held"]
    assert "vacuum leak" in emu.fault("vacuum-leak")
    code, text = run.finish(400)
    assert "grip_lost" in text, text[-3000:]                # detected and reported ...
    assert code in (0, 1), text[-3000:]
    steps = read_session(tmp_path / "s1").steps
    assert any(s.action is not None and s.action.status == "grip_lost" for s in steps) or "grip_lost" in text
    assert len(steps) >= 2                                  # ... and the loop went on from there
    if code == 0:
        assert emu.state()["success"], f"{held} dropped, then the run said success"


def test_camera_frames_that_stop_end_the_run_with_a_message(emulator, runs, tmp_path):
    emu, goal, run = in_first_action(emulator, runs, tmp_path)
    emu.fault("camera-stop")                                 # no frame ever again
    t0 = time.monotonic()
    code, text = run.finish(120)
    assert code != 0, text[-3000:]
    stopped, nxt = notice_of(text)
    assert "the camera sent no picture" in stopped and "check the camera" in nxt, (stopped, nxt)
    assert time.monotonic() - t0 < 90                        # a bounded wait, not a hang
    assert read_session(tmp_path / "s1").outcome != "interrupted"


def test_emergency_stop_then_release_power_on_brake_release(emulator, runs, tmp_path):
    emu, goal, run = in_first_action(emulator, runs, tmp_path)
    emu.fault("estop")
    code, text = run.finish(60)
    assert code == 1, text[-3000:]
    stopped, nxt = notice_of(text)
    assert "emergency stop" in stopped and "the safety system stopped the arm" in stopped and "vacuum" in stopped
    assert "release the e-stop" in nxt and "--resume" in nxt, nxt
    code, text = runs(emu, goal, tmp_path / "s2").finish(60)
    assert code == 2 and "emergency stop" in text and "release the e-stop" in text, text[-3000:]
    emu.fault("release")
    code, text = runs(emu, goal, tmp_path / "s3").finish(60)
    assert code == 2 and "power the arm on and release the brakes" in text, text[-3000:]
    assert dashboard(emu.host, "power on") == "Powering on"
    emu.wait_for(lambda s: s["robot_mode"] == "idle", 5, "powered on")
    assert dashboard(emu.host, "brake release") == "Brake releasing"
    emu.wait_for(lambda s: s["robot_mode"] == "running", 5, "brakes released")


def test_sigterm_stops_the_arm_and_closes_the_session(emulator, runs, tmp_path):
    emu, goal, run = in_first_action(emulator, runs, tmp_path)
    run.proc.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    emu.wait_for(lambda s: s["motion"] is None, 3.0, "the arm stopped")
    assert time.monotonic() - t0 < 3.0
    code, text = run.finish(60)
    assert code == 1, text[-3000:]
    stopped, nxt = notice_of(text)
    assert "SIGTERM" in stopped and "stopped the arm" in stopped and "--resume" in nxt, (stopped, nxt)
    assert read_session(tmp_path / "s1").outcome != "interrupted"


def test_connection_reset_during_a_move(emulator, runs, tmp_path):
    emu, goal, run = in_first_action(emulator, runs, tmp_path)
    emu.fault("drop", 8.0)                  # reset, refused for 8 s (ur-rtde's own reconnect fails)
    code, text = run.finish(90)
    assert code == 1, text[-3000:]          # a lost link, said in the notice below
    stopped, nxt = notice_of(text)
    assert "link to the arm's controller was lost" in stopped and "check the network cable" in nxt
    assert "remp-robot stopped the arm" not in stopped     # the stop could not be sent, and is not claimed
    assert "Reconnecting" not in text and "Traceback" not in text  # the library's console lines: the log's
    assert read_session(tmp_path / "s1").outcome != "interrupted"


def test_controller_restart_then_power_on(emulator, runs, tmp_path):
    emu, goal, run = in_first_action(emulator, runs, tmp_path)
    emu.fault("restart", 6.0)
    code, text = run.finish(90)
    assert code == 1, text[-3000:]          # a lost link, said in the notice below
    stopped, nxt = notice_of(text)
    assert "lost" in stopped and "power the arm on and release the brakes" in nxt, (stopped, nxt)
    st = emu.wait_for(lambda s: s["robot_mode"] == "power_off", 10, "the restarted controller")
    assert not st["program_running"] and st["motion"] is None
    time.sleep(6.5)                                          # the controller is back
    code, text = runs(emu, goal, tmp_path / "s2").finish(90)
    assert code == 2 and "power the arm on and release the brakes" in text, text[-3000:]


def test_a_fence_refusal_says_so_and_the_printed_command_runs_once_the_profile_is_fixed(emulator, tmp_path,
                                                                                        monkeypatch):
    import yaml

    monkeypatch.setenv("REMP_ROBOT_CELLS", str(tmp_path / "cells"))
    scene = lab_case(tmp_path)
    emu = emulator(scene, "--cell-out", "emu")
    settings_file = tmp_path / "cells" / "emu" / "cell.yaml"
    settings = yaml.safe_load(settings_file.read_text())
    settings.update(cell={"fence_max_z_m": 0.35}, loop={**settings["loop"], "planner": "hbfs"},
                    planning={"budget_s": 2, "workers": 1}, ur={**settings["ur"], "watchdog_hz": 1})
    settings_file.write_text(yaml.safe_dump(settings))       # a fence too low for the survey pose
    goal = goal_photo(scene, tmp_path)
    cmd = CLI + ["run", "--backend", "ur", "--cell", "emu", "--goal", str(goal), "--yes", "--record",
                 str(tmp_path / "s1")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=tmp_path)   # recordings/ there
    assert r.returncode == 1, r.stderr[-3000:]
    stopped, nxt = notice_of(r.stdout + r.stderr)
    assert "outside the safety fence was refused" in stopped and "nothing moved" in stopped, stopped
    assert "the vacuum was left as it was" in stopped and "start the run again" in nxt, nxt
    assert emu.state()["motion"] is None
    settings["cell"]["fence_max_z_m"] = 0.8
    settings_file.write_text(yaml.safe_dump(settings))
    again = subprocess.run(printed_command(nxt) + ["--json"], capture_output=True, text=True, timeout=400,
                           cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads(again.stdout)["success"] and emu.state()["success"]
