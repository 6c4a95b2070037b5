"""Sessions (issue 7): record a sim run, survive SIGKILL, replay offline, report."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.conftest import DATA, FAST_MOTION
from remp_robot.cli import session_cmds  # noqa: F401  (registers replay, report, sessions)
from remp_robot.cli.main import app
from remp_robot.config import load_config
from remp_robot.model.io import plan_to_dict
from remp_robot.session import SessionFormatError
from remp_robot.session.reader import list_sessions, read_session

pytestmark = pytest.mark.slow  # records a whole sim run once for the module: started first when run in parallel

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "recordings" / "sample-4.1"
SMALL = ["camera.width=848", "camera.height=480", "camera.fx=424", "camera.fy=424", "camera.cx=424",
         "camera.cy=240", "loop.planner=hbfs", "planning.workers=1", *FAST_MOTION]


def _invoke(args):
    res = CliRunner().invoke(app, [str(a) for a in args])
    assert "Traceback" not in res.output, res.output
    return res


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from remp_robot.session.simrun import record_sim_run

    from tests.e2e.test_lab_path import lab_case

    base = tmp_path_factory.mktemp("rec")
    out = base / "run-lab2"
    cfg = load_config(None, SMALL)
    result, rec = record_sim_run(lab_case(base), out, cfg, color_format="png")  # two boxes: a short whole run
    return result, rec, cfg


def test_a_recorded_run_reads_back_step_for_step(recorded):
    result, rec, cfg = recorded
    s = read_session(rec.dir)
    assert not s.truncated and s.partial_step is None
    assert s.outcome == ("success" if result.success else "stopped" if result.stopped else "failed")
    assert [st.index for st in s.steps] == [st.index for st in result.steps]
    assert s.actions == result.actions
    assert s.config == cfg
    assert {"config.yaml", "version.json", "goal.png", "goal.height.png", "declared_scene.json"} <= set(s.attachments)
    assert s.scene is not None and s.scene.ids == result.scene.ids
    np.testing.assert_allclose(s.scene.goal_state, result.scene.goal_state, atol=1e-5)
    for got, want in zip(s.steps, result.steps):
        f = got.frame
        assert np.array_equal(f.color, want.frame.color)  # PNG colour: lossless
        assert np.array_equal(f.depth_raw, want.frame.depth_raw)
        assert f.depth_scale_m == want.frame.depth_scale_m and f.intrinsics == want.frame.intrinsics
        np.testing.assert_allclose(f.T_camera_in_workspace, want.frame.T_camera_in_workspace, atol=1e-12)
        np.testing.assert_allclose(got.state, want.state, atol=1e-5)
        np.testing.assert_allclose(got.perceived_poses, [o.pose for o in want.perceived.objects], atol=1e-5)
        assert got.step_msg.errors.keys() == want.errors.keys()
        assert (got.plan_msg is None) == (want.plan is None)
        if want.plan is not None:
            assert got.plan_msg.plan == json.loads(json.dumps(plan_to_dict(want.plan)))
        want_cmds = want.report.commands if want.report is not None else []
        assert [c.command for c in got.commands] == [json.loads(json.dumps(c)) for c, _ in want_cmds]
        assert np.array_equal(got.labels, want.perceived.segmentation.labels)
    idx = json.loads((rec.dir / "session.json").read_text())
    assert idx["outcome"] == s.outcome and idx["steps"] == len(s.steps)
    res = _invoke(["sessions", rec.dir.parent, "--json"])
    assert res.exit_code == 0
    (row,) = json.loads(res.stdout)["sessions"]
    assert row["outcome"] == s.outcome and row["steps"] == len(s.steps) and row["duration_s"] > 0


def test_a_session_says_what_recording_cost_the_run(recorded):
    _, rec, _ = recorded
    s = read_session(rec.dir)
    cost = s.summary.recording_s
    assert cost == json.loads((rec.dir / "session.json").read_text())["recording_s"]
    assert cost["writer"] <= rec.cost_s()["writer"]  # what close did after writing the summary comes on top
    # every look encodes and writes images and every step is flushed: never free, never the whole run
    assert 0 < cost["writer"] < s.summary.duration_s
    assert 0 < cost["arm_frames"] < s.summary.duration_s  # the arm moved: its frames were sent
    assert rec._arm is not None and rec._arm.samples > 0


def test_a_run_killed_mid_way_keeps_every_completed_step(tmp_path):
    out = tmp_path / "killed"
    from tests.e2e.test_lab_path import lab_case

    cmd = [sys.executable, "-m", "remp_robot.session.simrun", str(lab_case(tmp_path)), str(out)]
    for s in SMALL:
        cmd += ["--set", s]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    index = out / "session.json"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if json.loads(index.read_text())["steps"] >= 1:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    idx = json.loads(index.read_text())
    assert idx["outcome"] == "running" and idx["steps"] >= 1
    s = read_session(out)
    assert s.truncated and s.summary is None and s.outcome == "interrupted"
    assert len(s.steps) >= idx["steps"]  # the index is written after the step's records
    assert [st.index for st in s.steps] == list(range(len(s.steps)))
    for st in s.steps:
        assert st.frame.depth_raw.shape == (480, 848) and len(st.state) == 2
    assert s.steps[0].plan is not None
    (row,) = list_sessions(tmp_path)
    assert row.outcome == "interrupted"  # its process is gone
    res = _invoke(["report", out, "--out", tmp_path / "report", "--json"])
    assert res.exit_code == 0, res.output


def test_a_cut_off_or_corrupt_file_reads_to_its_last_whole_step_or_fails_clearly(tmp_path):
    data = (SAMPLE / "session.mcap").read_bytes()
    full = read_session(SAMPLE)
    counts = []
    for frac in (0.35, 0.7, 0.999):
        d = tmp_path / f"cut-{frac}"
        d.mkdir()
        (d / "session.mcap").write_bytes(data[: int(len(data) * frac)])
        s = read_session(d)
        assert len(s.steps) <= len(full.steps)
        assert all(st.frame.color.shape == (480, 848, 3) for st in s.steps)
        counts.append(len(s.steps))
        if frac < 0.9:
            assert s.truncated and s.summary is None
    assert counts == sorted(counts) and counts[0] < counts[1] < len(full.steps)
    assert counts[-1] == len(full.steps)  # only the summary section after the data was lost
    # nothing readable: cut inside the first records, not MCAP at all, no file
    bad = {"head": data[:40], "junk": b"this is not an mcap file\n" * 10, "zeros": bytes(1000)}
    for name, blob in bad.items():
        d = tmp_path / name
        d.mkdir()
        (d / "session.mcap").write_bytes(blob)
        with pytest.raises(SessionFormatError):
            read_session(d)
        for verb in (["replay", d, "--json"], ["report", d, "--out", tmp_path / "r"]):
            res = _invoke(verb)
            assert res.exit_code == 2, (name, res.output)
            assert "error:" in res.output
    res = _invoke(["replay", tmp_path / "nowhere"])
    assert res.exit_code == 2
    # bytes overwritten in the middle: the steps before them still read
    d = tmp_path / "smashed"
    d.mkdir()
    mid = len(data) // 2
    (d / "session.mcap").write_bytes(data[:mid] + b"\xff" * 64 + data[mid + 64:])
    s = read_session(d)
    assert 0 < len(s.steps) < len(full.steps)


def test_replaying_the_sample_gives_the_recorded_poses():
    s = read_session(SAMPLE)
    assert s.outcome == "success" and len(s.steps) >= 3
    res = _invoke(["replay", SAMPLE, "--json"])
    out = json.loads(res.stdout)
    assert res.exit_code == 0, out["differences"]
    assert out["ok"] is True and out["differences"] == [] and out["steps"] == len(s.steps)
    assert all(row["state_max_m"] <= 0.002 for row in out["per_step"])
    planned = [row for row in out["per_step"] if "recorded_first" in row]
    assert planned and all(r["replayed_first"]["object"] == r["recorded_first"]["object"] for r in planned)


def test_replay_with_other_parameters_reports_the_differences():
    res = _invoke(["replay", SAMPLE, "--no-plan", "--set", "perception.resolution_m=0.004", "--tol-m", "0.0002",
                   "--json"])
    assert res.exit_code == 1, res.output
    out = json.loads(res.stdout)
    assert out["ok"] is False and out["config_changes"]["perception.resolution_m"] == [0.002, 0.004]
    kinds = {d["kind"] for d in out["differences"]}
    assert kinds & {"perceived_pose", "state", "scene"}
    assert _invoke(["replay", SAMPLE, "--set", "perception.nope=1"]).exit_code == 2


def test_the_report_renders(tmp_path):
    res = _invoke(["report", SAMPLE, "--out", tmp_path / "rep", "--json"])
    assert res.exit_code == 0, res.output
    path = Path(json.loads(res.stdout)["path"])
    page = path.read_text()
    pngs = re.findall(r"<img src='([^']+)'", page)
    steps = len(read_session(SAMPLE).steps)
    assert {f"step-{k:02d}.png" for k in range(steps)} | {"goal.png", "timeline.png"} == set(pngs)
    for name in pngs:
        blob = (path.parent / name).read_bytes()
        assert blob[:8] == b"\x89PNG\r\n\x1a\n" and len(blob) > 5000
    assert "success" in page and "commands" in page


def test_sessions_lists_the_sample_and_plan_figure_draws(tmp_path):
    res = _invoke(["sessions", SAMPLE.parent, "--json"])
    assert res.exit_code == 0
    rows = {Path(r["path"]).name: r for r in json.loads(res.stdout)["sessions"]}
    assert rows["sample-4.1"]["outcome"] == "success" and rows["sample-4.1"]["steps"] >= 3
    assert _invoke(["sessions", tmp_path / "missing"]).exit_code == 2
    from remp_robot.geometry.scene_rules import load_scene
    from remp_robot.model.io import read_plan
    from remp_robot.session.draw import plan_figure

    png = plan_figure(load_scene(DATA / "scene-5.1.json"), read_plan(DATA / "plan-5.1.json"), tmp_path / "p.png")
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 5000
