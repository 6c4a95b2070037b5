"""``--live``: a real run serves its session's channels to a Foxglove WebSocket client while
the arm moves, and the run's result is the same as without it (sim and emulated lab cell)."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.conftest import FAST_MOTION, as_sets
from tests.emulator.support import CLI, Emulator
from tests.live.client import collect, free_port

pytestmark = pytest.mark.slow  # whole runs with a viewer: started first when run in parallel

SMALL = ["camera.width=848", "camera.height=480", "camera.fx=424", "camera.fy=424", "camera.cx=424",
         "camera.cy=240", "loop.planner=hbfs", "planning.workers=1", *FAST_MOTION]
TOPICS = ["/scene", "/tf", "/camera/color"]


def _goal(scene: Path, tmp_path: Path) -> Path:
    out = tmp_path / "goal.png"
    r = subprocess.run(CLI + ["capture", "--backend", "sim", "--scene", str(scene), "--state", "goal", "--out",
                              str(out), *as_sets(SMALL)], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return out


def _run_live(cmd: list[str], tmp_path: Path) -> tuple[dict, dict, str]:
    """Run ``cmd --live 127.0.0.1:PORT --json`` with a client on it; ``(result, what came, stderr)``."""
    port = free_port()
    err = open(tmp_path / "live.err", "w+")
    proc = subprocess.Popen(cmd + ["--live", f"127.0.0.1:{port}", "--json"], stdout=subprocess.PIPE, stderr=err,
                            text=True)
    try:
        got = collect(f"ws://127.0.0.1:{port}", TOPICS, want=3, timeout_s=240, alive=lambda: proc.poll() is None)
        out, _ = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        err.seek(0)
        stderr = err.read()
        err.close()
    assert proc.returncode in (0, 1), stderr[-3000:]
    return json.loads(out), got, stderr


def _check_stream(got: dict, arm: bool = True) -> None:
    import foxglove.messages  # noqa: F401  (the decoders come from the SDK's schemas)

    msgs = got["messages"]
    for topic in TOPICS:
        assert len(msgs[topic]) >= 3, (topic, len(msgs[topic]))
        assert any(alive for _, _, alive in msgs[topic]), f"{topic}: nothing came while the run went on"
    scene = [m for _, m, _ in msgs["/scene"]]
    ids = {e.id for m in scene for e in m.entities}
    assert {"table", "fence"} <= ids and any(i.startswith("object/") for i in ids) and \
        any(i.startswith("goal/") for i in ids)
    assert any(i.startswith("plan/") for i in ids)  # the planned actions as paths
    frames = {(t.parent_frame_id, t.child_frame_id) for _, tf, _ in msgs["/tf"] for t in tf.transforms}
    assert {("world", "base"), ("base", "workspace")} <= frames
    if arm:
        assert {("wrist_3_link", "flange"), ("flange", "tcp"), ("flange", "camera_optical")} <= frames
    img = msgs["/camera/color"][0][1]
    assert img.format in ("png", "jpeg") and len(img.data) > 1000 and img.frame_id == "camera"
    stamps = [t for t, _, _ in msgs["/scene"]]
    assert len(set(stamps)) >= 2  # stamped when each part happened, not once per run


def _same_result(a: dict, b: dict) -> None:
    """The same outcome: success, actions, steps, why it stopped; the objects' final errors
    agree within the execution tolerance (two runs without --live differ by as much: the
    planner's budget is wall-clock time and the simulated contacts are not bit-exact)."""
    from remp_robot.config import Config

    tol = Config().execution
    for k in ("success", "actions", "steps", "stopped"):
        assert a[k] == b[k], (k, a[k], b[k])
    assert a["objects"].keys() == b["objects"].keys()
    for oid in a["objects"]:
        ea, eb = a["objects"][oid], b["objects"][oid]
        assert abs(ea["position_error_m"] - eb["position_error_m"]) <= tol.position_tolerance_m, oid
        assert abs(ea["angle_error_rad"] - eb["angle_error_rad"]) <= tol.angle_tolerance_rad, oid


def test_a_sim_run_with_live_streams_its_channels_and_ends_as_without(tmp_path):
    from tests.e2e.test_lab_path import lab_case

    scene = lab_case(tmp_path)  # two boxes: the whole run twice at a fraction of a paper case's cost
    goal = _goal(scene, tmp_path)
    cmd = CLI + ["run", "--backend", "sim", "--scene", str(scene), "--goal", str(goal), "--no-record",
                 *as_sets(SMALL)]
    live, got, stderr = _run_live(cmd, tmp_path)
    assert "live view: ws://127.0.0.1:" in stderr and "warning" not in stderr
    assert live["live"].startswith("ws://127.0.0.1:") and live["session"] is None
    _check_stream(got)
    plain = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=400)
    assert plain.returncode in (0, 1), plain.stderr[-3000:]
    _same_result(live, json.loads(plain.stdout))


@pytest.fixture
def emulated(tmp_path):
    from tests.e2e.test_lab_path import lab_case

    scene = lab_case(tmp_path)
    started = []

    def start():
        e = Emulator(scene, tmp_path, args=("--rate", "125"))
        started.append(e)
        return e.start()

    yield scene, start
    for e in started:
        e.stop()


def test_an_emulated_lab_run_with_live_streams_while_the_arm_moves(emulated, tmp_path):
    from tests.e2e.test_lab_path import RUN_ARGS

    scene, start = emulated
    goal = _goal(scene, tmp_path)
    results = []
    for live in (True, False):
        emu = start()
        cmd = CLI + ["run", "--backend", "ur", "--config", str(emu.config), "--goal", str(goal), "--yes",
                     "--push-rule", "height", "--no-record", *RUN_ARGS]
        if live:
            out, got, _ = _run_live(cmd, tmp_path)
            _check_stream(got)
        else:
            r = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=400)
            assert r.returncode in (0, 1), r.stderr[-3000:]
            out = json.loads(r.stdout)
        emu.stop()
        results.append(out)
    assert results[0]["success"]
    _same_result(results[0], results[1])


SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1"


def test_replay_live_plays_the_sessions_own_channels(tmp_path):
    cmd = CLI + ["replay", str(SAMPLE), "--no-plan", "--speed", "4"]  # a quarter of the recorded time
    out, got, stderr = _run_live(cmd, tmp_path)
    assert out["ok"] and out["steps"] == 7
    assert out["played"]["watched"] and out["played"]["messages"] == out["played"]["of"] > 300, stderr[-2000:]
    _check_stream(got, arm=False)


def test_emulate_serve_live_shows_the_emulated_truth_and_the_arm(emulated, tmp_path):
    from remp_robot.model.urdf import JOINT_NAMES

    scene, _ = emulated
    port = free_port()
    emu = Emulator(scene, tmp_path, args=("--rate", "125", "--live", f"127.0.0.1:{port}"))
    emu.start()
    try:
        got = collect(f"ws://127.0.0.1:{port}", ["/scene", "/tf", "/remp/vacuum"], want=3, timeout_s=60,
                      alive=lambda: emu.proc.poll() is None)
    finally:
        emu.stop()
    msgs = got["messages"]
    assert all(len(v) >= 3 for v in msgs.values()), {k: len(v) for k, v in msgs.items()}
    children = {t.child_frame_id for _, m, _ in msgs["/tf"] for t in m.transforms}
    assert {f"{j}_link" for j in JOINT_NAMES} | {"tcp", "camera_optical"} <= children
    ids = {e.id for _, m, _ in msgs["/scene"] for e in m.entities}
    assert {"object/a", "object/b", "goal/a", "goal/b", "table", "fence"} <= ids
    assert emu.proc.returncode is not None  # the server went with the command
