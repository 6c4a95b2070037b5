"""``run --resume SESSION``'s inputs from a recorded session (session/resume.py); the whole
sequence on the emulated cell is in tests/e2e/test_lab_path_faults.py."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from remp_robot.config import load_config
from remp_robot.errors import InputError
from remp_robot.session.resume import resume_inputs
from remp_robot.session import INDEX_NAME
from remp_robot.session.recorder import SessionRecorder

GOAL_BYTES = b"\x89PNG\r\n\x1a\n not really a photo, copied as it is"


@pytest.fixture
def stopped_session(tmp_path):
    goal = tmp_path / "goal.png"
    goal.write_bytes(GOAL_BYTES)
    cfg = load_config(None, ["loop.planner=hbfs", "planning.budget_s=2", "ur.host=127.0.5.5", "ur.watchdog_hz=2"])
    rec = SessionRecorder(tmp_path / "s1", cfg, name="lab2", goal_photo=goal, seed=7, fsync=False,
                          calibration_dir=None, meta={"backend": "ur", "dry_run": False})
    rec.close(outcome="stopped")
    return tmp_path / "s1"


def test_the_session_s_goal_config_and_seed_come_back(stopped_session, tmp_path):
    r = resume_inputs(stopped_session)
    try:
        assert r.goal.read_bytes() == GOAL_BYTES
        cfg = load_config(r.config)
        assert (cfg.loop.planner, cfg.planning.budget_s, cfg.ur.host, cfg.ur.watchdog_hz) == ("hbfs", 2.0,
                                                                                              "127.0.5.5", 2.0)
        assert (r.backend, r.seed, r.scene) == ("ur", 7, None)
        assert r.record == tmp_path / "s1-resume"
        assert r.meta == {"resumed_from": str(stopped_session.resolve()), "resumed_after_steps": 0,
                          "resumed_outcome": "stopped"}
    finally:
        r.cleanup()
    assert not r.goal.exists()                    # the temporary copies go with it
    (tmp_path / "s1-resume").mkdir()
    assert resume_inputs(stopped_session / "session.mcap").record == tmp_path / "s1-resume-2"


def test_a_config_file_merges_over_the_session_s(stopped_session, tmp_path):
    extra = tmp_path / "more.yaml"
    extra.write_text("planning:\n  budget_s: 5\n")
    r = resume_inputs(stopped_session, config=extra, no_record=True)
    cfg = load_config(r.config)
    assert (cfg.loop.planner, cfg.planning.budget_s, r.record) == ("hbfs", 5.0, None)


def test_a_goal_of_its_own_is_refused(stopped_session, tmp_path):
    with pytest.raises(InputError, match="the goal is the session's goal photo"):
        resume_inputs(stopped_session, goal=tmp_path / "other.png")


def test_a_run_still_going_is_not_resumed(stopped_session):
    idx = stopped_session / INDEX_NAME
    doc = json.loads(idx.read_text())
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        idx.write_text(json.dumps({**doc, "outcome": "running", "pid": live.pid}))
        with pytest.raises(InputError, match=f"still going \\(pid {live.pid}\\)"):
            resume_inputs(stopped_session)
    finally:
        live.kill()
        live.wait(10)
    assert resume_inputs(stopped_session).backend == "ur"     # its process gone: the index is stale


def test_no_session_there_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no session here"):
        resume_inputs(tmp_path / "nothing")
