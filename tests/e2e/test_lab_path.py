"""The lab path end to end on the emulated cell: `emulate serve` (a subprocess), a goal
photo from the sim, `run --backend ur --config <config-out> --yes`, then the emulator's
own truth (`emulate state --json`) says every object is at its goal."""
from __future__ import annotations

import json
import subprocess

import pytest

pytest.importorskip("rtde_control")
pytest.importorskip("pyrealsense2")

from remp_robot.model.io import scene_to_dict, write_json  # noqa: E402
from tests.conftest import FAST_MOTION, as_sets, make_scene, obj, rect  # noqa: E402
from tests.emulator.support import CLI, Emulator  # noqa: E402

# ur.watchdog_hz=1: on a 2-core CI box running the emulator (physics, RTDE, renders) beside the
# client, scheduling gaps of 0.1-0.2 s trip a 10 or 5 Hz watchdog, and at load ~8 (a parallel
# `yes`) gaps of 0.5 s tripped 2 Hz in 3 of 6 protective-stop-and-resume runs (the controller
# then stops the script, as a real one would); the cable-pull test, which checks the stop
# within 1 s of silence, sets 2 Hz itself (WATCHDOG_2HZ)
RUN_ARGS = ["--planner", "hbfs", "--budget", "2", "--workers", "1", "--set", "ur.watchdog_hz=1", *as_sets(FAST_MOTION)]
WATCHDOG_2HZ = ["--set", "ur.watchdog_hz=2"]


def lab_case(tmp_path, push: bool = False):
    """Two boxes; with ``push`` the second is pushed (``--push-rule height``: it is the tall one)."""
    scene = make_scene(obj("a", rect(0.10, 0.07), [0.25, 0.28, 0.3], [0.40, 0.22, 0.0], height=0.04),
                       obj("b", rect(0.09, 0.09), [0.55, 0.30, 0.0], [0.58, 0.20, 0.0],
                           "push" if push else "pick_place", height=0.07 if push else 0.05), name="lab2")
    path = tmp_path / "lab2.json"
    write_json(path, scene_to_dict(scene))
    return path


def goal_photo(scene, tmp_path):
    out = tmp_path / "goal.png"
    r = subprocess.run(CLI + ["capture", "--backend", "sim", "--scene", str(scene), "--state", "goal",
                              "--out", str(out)], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture
def emulator(tmp_path, request):
    started = []

    def start(scene, *args):
        e = Emulator(scene, tmp_path, args=("--rate", "125", *args))   # 125 Hz: less CPU on CI
        started.append(e)
        return e.start()

    yield start
    for e in started:
        e.stop()
        assert e.proc.returncode is not None


def run_cmd(emu, goal, tmp_path, *extra, timeout_s: float = 300):
    session = tmp_path / "session"
    cmd = CLI + ["run", "--backend", "ur", "--config", str(emu.config), "--goal", str(goal), "--yes",
                 "--push-rule", "height", "--record", str(session), *RUN_ARGS, *extra]
    return cmd, session


@pytest.mark.slow  # a whole case in real time
def test_a_whole_case_on_the_emulated_cell(emulator, tmp_path):
    scene = lab_case(tmp_path)
    emu = emulator(scene)
    goal = goal_photo(scene, tmp_path)
    assert not emu.state()["success"]
    cmd, session = run_cmd(emu, goal, tmp_path, "--json")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-1500:] + r.stderr[-3000:]  # stdout: the result, with why it stopped
    out = json.loads(r.stdout)
    assert out["success"] and out["actions"] >= 2
    assert out["session"] == str(session) and (session / "session.mcap").exists()
    st = json.loads(subprocess.run(CLI + ["emulate", "state", "--host", emu.host, "--json"], capture_output=True,
                                   text=True, timeout=30).stdout)
    assert st["success"], st["objects"]
    assert all(o["position_error_m"] < 0.005 for o in st["objects"].values())
    assert st["safety_mode"] == "normal" and st["held"] is None
