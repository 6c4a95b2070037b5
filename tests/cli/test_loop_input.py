"""``run`` and ``demo``: bad input is exit 2 with one line, no traceback: a planner or
segmenter name that is none of the registered ones (found before a cell is opened or a
goal photo read), a session folder that cannot be made, the scene push rule without a case."""
from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import DATA


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "remp_robot.cli.main", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, said", [
    (["run", "--goal", "/nonexistent/goal.png", "--scene", str(DATA / "scene-5.1.json"), "--planner", "bogus",
      "--no-record"], "'--planner' / '-p': 'bogus' is not one of 'hbfs', 'pmmr'"),  # a choice of --help
    (["demo", "--set", "loop.planner=bogus", "--no-record", "--json"], "unknown planner 'bogus'"),
    (["run", "--goal", "/nonexistent/goal.png", "--backend", "ur", "--robot-ip", "10.0.0.2", "--segmenter", "bogus"],
     "'--segmenter': 'bogus' is not one of 'depth', 'sam'"),
    (["run", "--goal", "/nonexistent/goal.png", "--backend", "ur", "--robot-ip", "10.0.0.2", "--set",
      "perception.segmenter=bogus"], "unknown segmenter 'bogus'"),
])
def test_an_unknown_planner_or_segmenter_is_exit_2_with_one_line(args, said):
    r = _run(*args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("remp-robot: error:")]
    assert len(lines) == 1 and said in lines[0]


@pytest.fixture(scope="module")
def goal(tmp_path_factory):
    pytest.importorskip("pybullet")
    path = tmp_path_factory.mktemp("goal") / "goal.png"
    r = _run("capture", "--scene", str(DATA / "scene-5.1.json"), "--state", "goal", "--out", str(path))
    assert r.returncode == 0, r.stderr
    return path


def test_a_session_folder_that_cannot_be_made_is_exit_2_with_one_line(goal):
    r = _run("run", "--goal", str(goal), "--scene", str(DATA / "scene-5.1.json"), "--record", "/proc/remp-x/s",
             "--json")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("remp-robot: error:")]
    assert len(lines) == 1 and "/proc/remp-x/s" in lines[0]


def test_the_scene_push_rule_without_a_case_is_refused_before_the_arm_moves(goal, monkeypatch):
    """``loop.push_rule=scene`` (the default) reads the case file: on the lab cell without
    ``--scene`` that is exit 2 once connected, before the confirmation and the first look."""
    from typer.testing import CliRunner

    import remp_robot.cli.loop_cmds  # noqa: F401  (registers `run` on the app)
    from remp_robot.cli.main import app

    calls: list[str] = []

    class Cell:
        def disconnect(self):
            calls.append("disconnect")

        def __getattr__(self, name):  # the robot, camera, table ...: nothing else may be touched
            calls.append(name)
            raise AssertionError(f"cell.{name} used before the refusal")

    monkeypatch.setattr("remp_robot.cli.cell.open_cell", lambda backend, cfg, **kw: Cell())
    res = CliRunner().invoke(app, ["run", "--goal", str(goal), "--backend", "ur", "--robot-ip", "10.0.0.2",
                                   "--yes", "--no-record"])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        "remp-robot: error: loop.push_rule=scene needs a case file (--scene): set loop.push_rule (size, height, none "
        "or all) in the cell profile's cell.yaml, or pass --push-rule"]
    assert calls == ["disconnect"]


def test_resume_into_the_resumed_session_s_own_folder_is_refused_and_leaves_it_as_it_was(tmp_path):
    from typer.testing import CliRunner

    import remp_robot.cli.loop_cmds  # noqa: F401  (registers `run` on the app)
    from remp_robot.cli.main import app
    from remp_robot.config import load_config
    from remp_robot.session.recorder import SessionRecorder

    photo = tmp_path / "goal.png"
    photo.write_bytes(b"\x89PNG\r\n\x1a\n copied as it is")
    rec = SessionRecorder(tmp_path / "s1", load_config(None, ["ur.host=127.0.5.5"]), name="lab", goal_photo=photo,
                          fsync=False, calibration_dir=None, meta={"backend": "ur", "dry_run": False})
    rec.close(outcome="stopped")
    before = (tmp_path / "s1" / "session.mcap").read_bytes()
    res = CliRunner().invoke(app, ["run", "--resume", str(tmp_path / "s1"), "--record", str(tmp_path / "s1"), "--yes"])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        f"remp-robot: error: --record {tmp_path / 's1'}: that is the session being resumed, which is left as it was; "
        "give another folder, or none for s1-resume beside it"]
    assert (tmp_path / "s1" / "session.mcap").read_bytes() == before
