"""``bench --ray-address``: a real Ray head on 127.0.0.1, a sweep through it, overruns, lost workers, Ctrl-C.

One head for the module (``ray start --head --block`` in a session of its own, 2 CPUs,
free loopback ports); its finalizer stops it and checks that no process of it is left.
The test planners live in ``tests.bench.planners``, which the Ray workers import.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from remp_robot import procs
from remp_robot.bench.ray_head import LocalRayHead, free_ports
from remp_robot.bench.rows import read_runs
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from tests.bench.planners import alive, parent_of, wait_dead, wait_note

pytest.importorskip("ray")

pytestmark = pytest.mark.slow  # a real Ray head and sweeps through it: started first when run in parallel

ROOT = Path(__file__).resolve().parents[2]
SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])
CLI = "import sys, tests.bench.planners; from remp_robot.cli.main import main; sys.argv[0] = 'remp-robot'; main()"


def _scene(name: str, *moves) -> Scene:
    objs = tuple(ObjectSpec(f"o{k}", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([*s, 0.0]), np.array([*g, 0.0]))
                 for k, (s, g) in enumerate(moves))
    return Scene(name, Workspace(0.78, 0.52), objs)


def _processes_mentioning(text: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text.encode() in (d / "cmdline").read_bytes() and alive(int(d.name)):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@pytest.fixture(scope="module")
def head():
    h = LocalRayHead(num_cpus=2, start_timeout_s=90, env={"PYTHONPATH": str(ROOT)})
    h.start()
    session, temp_dir = h.session, str(h.temp_dir)
    try:
        yield h
    finally:
        h.stop()
        assert procs.members(session) == [], "a process of the Ray head outlived it"
        assert _processes_mentioning(temp_dir) == [], "a raylet/GCS/worker of the test head is still running"


@pytest.fixture
def case_dir(tmp_path) -> Path:
    d = tmp_path / "cases"
    write_json(d / "chain.json", scene_to_dict(_scene("chain", ((0.2, 0.2), (0.4, 0.2)), ((0.4, 0.2), (0.6, 0.2)))))
    write_json(d / "swap.json", scene_to_dict(_scene("swap", ((0.2, 0.3), (0.5, 0.3)), ((0.5, 0.3), (0.2, 0.3)))))
    return d


@pytest.fixture
def notes(tmp_path) -> Path:
    d = tmp_path / "notes"
    d.mkdir()
    return d


def _env(**extra: str) -> dict[str, str]:
    env = {**os.environ, **LocalRayHead.env(), "PYTHONPATH": str(ROOT), **extra}
    if "RAY_ADDRESS" not in extra:
        env.pop("RAY_ADDRESS", None)
    return env


def _bench_args(notes: Path, *args: str) -> list[str]:
    # The Ray workers get the notes folder through a runtime environment, as a cluster user would.
    return [sys.executable, "-c", CLI, "bench", *args, "--ray-runtime-env", json.dumps({"env_vars": {"T_RUN_DIR": str(notes)}})]


def _bench(notes: Path, *args: str, env: dict[str, str] | None = None, timeout: float = 120):
    return subprocess.run(_bench_args(notes, *args), cwd=ROOT, env=env or _env(), capture_output=True, text=True,
                          timeout=timeout)


def _rows(out: Path) -> list[dict]:
    path = out / "rows.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def test_a_sweep_through_ray_then_resumed_with_auto(head, case_dir, notes, tmp_path):
    out = tmp_path / "b"
    res = _bench(notes, str(case_dir), "--planner", "tr-direct", "--trials", "2", "--workers", "2",
                 "--ray-address", head.address, "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr[-2000:]
    payload = json.loads(res.stdout)  # nothing else on stdout
    assert payload["runs"] == 4 and payload["planners"]["tr-direct"]["completion"] == 0.5
    rows = read_runs(out)
    assert sorted((r.case, r.seed, r.status) for r in rows) == [
        ("chain", 0, "solved"), ("chain", 1, "solved"), ("swap", 0, "unsolved"), ("swap", 1, "unsolved")]
    for r in rows:
        assert Path(r.plan_path).is_file() and r.valid
        note = json.loads((notes / f"direct-{r.case}-s{r.seed}.json").read_text())
        assert note["workers"] == 2  # planned with the 2 CPUs Ray gave the task
    # RAY_ADDRESS names the cluster for `auto`; --resume runs only the new trial's seed.
    res = _bench(notes, str(case_dir), "--planner", "tr-direct", "--trials", "3", "--workers", "2",
                 "--ray-address", "auto", "--resume", str(out), "--json", env=_env(RAY_ADDRESS=head.address))
    assert res.returncode == 0, res.stderr[-2000:]
    again = read_runs(out)
    assert [(r.case, r.seed, r.wall_s) for r in again[:4]] == [(r.case, r.seed, r.wall_s) for r in rows]
    assert sorted((r.case, r.seed) for r in again[4:]) == [("chain", 2), ("swap", 2)]
    assert json.loads(res.stdout)["runs"] == 6


def test_an_overrun_is_a_timeout_row_and_leaves_no_process(head, case_dir, notes, tmp_path):
    out = tmp_path / "b"
    t0 = time.monotonic()
    res = _bench(notes, str(case_dir / "chain.json"), "--planner", "tr-hold", "--trials", "1", "--workers", "1",
                 "--hard-limit", "8", "--ray-address", head.address, "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr[-2000:]
    assert time.monotonic() - t0 < 90
    (row,) = read_runs(out)
    assert row.status == "timeout" and row.error == "killed after 8 s" and 8 <= row.wall_s < 20
    note = wait_note(notes, "hold-chain-s0", 1)
    assert wait_dead([note["pid"], note["worker"]]) == []


def test_a_worker_killed_mid_run_is_a_row_not_a_hang(head, case_dir, notes, tmp_path):
    out = tmp_path / "b"
    bench = subprocess.Popen(_bench_args(notes, str(case_dir / "chain.json"), "--planner", "tr-hold", "--trials", "1",
                                         "--workers", "1", "--hard-limit", "120", "--ray-address", head.address,
                                         "--out", str(out), "--json"),
                             cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        note = wait_note(notes, "hold-chain-s0", 60)
        # The run is a grandchild of the Ray worker running the task (a waiting process between).
        worker = parent_of(note["parent"])
        assert "ray::" in Path(f"/proc/{worker}/cmdline").read_text(errors="replace")
        os.kill(worker, signal.SIGKILL)
        stdout, stderr = bench.communicate(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.communicate(timeout=10)
    assert bench.returncode == 1, stderr[-2000:]  # a crashed run
    (row,) = read_runs(out)
    assert row.status == "crashed" and row.error.startswith("ray: "), row.error
    assert json.loads(stdout)["crashed"] == 1
    assert wait_dead([note["pid"], note["worker"]]) == []  # its lifeline ended the run


def test_ctrl_c_keeps_the_finished_rows_and_ends_the_runs(head, case_dir, notes, tmp_path):
    out = tmp_path / "b"
    bench = subprocess.Popen(_bench_args(notes, str(case_dir / "chain.json"), "--planner", "tr-direct", "--planner",
                                         "tr-hold", "--trials", "1", "--workers", "1", "--hard-limit", "120",
                                         "--ray-address", head.address, "--out", str(out), "--json"),
                             cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        note = wait_note(notes, "hold-chain-s0", 60)
        deadline = time.monotonic() + 60
        while not (len(_rows(out)) == 1) and time.monotonic() < deadline:
            time.sleep(0.1)
        bench.send_signal(signal.SIGINT)
        _, stderr = bench.communicate(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.communicate(timeout=10)
    assert bench.returncode == 130, stderr[-2000:]
    assert "--resume" in stderr
    assert [(r["planner"], r["outcome"]) for r in _rows(out)] == [("tr-direct", "solved")]
    assert wait_dead([note["pid"], note["worker"]], timeout_s=20) == []


def test_nothing_listening_is_exit_2_at_once(case_dir, notes, tmp_path):
    (port,) = free_ports(1)
    t0 = time.monotonic()
    res = _bench(notes, str(case_dir), "--planner", "tr-direct", "--ray-address", f"127.0.0.1:{port}",
                 "--out", str(tmp_path / "b"), timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    assert f"cannot connect to Ray at 127.0.0.1:{port}" in res.stderr
    assert time.monotonic() - t0 < 30


SWEEP = """
import sys
from pathlib import Path
from remp_robot.bench.rows import RowContext
from remp_robot.bench.runner import collect_cases
from remp_robot.bench.sweep import sweep, tasks
from tests.bench.test_sweep import fake_run
cases, out, address = sys.argv[1:]
ctx = RowContext.here("loop", {"bench": "loop", "backend": "sim"}, "remp-robot bench loop cases")
sweep(tasks(collect_cases([cases]), ["pmmr"], 2, 0), fake_run, {"fail_seed": 1}, out, ctx, ray_address=address)
"""


def test_a_sweep_on_ray_writes_a_row_per_task_with_its_node(head, case_dir, tmp_path):
    """The sim/loop/perception sweep through Ray: the rows of ``fake_run``, each naming the node it ran on."""
    from remp_robot.bench.rows import read_rows

    out = tmp_path / "sweep"
    res = subprocess.run([sys.executable, "-c", SWEEP, str(case_dir), str(out), head.address], cwd=ROOT, env=_env(),
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    rows = read_rows(out)
    assert sorted((r.case, r.seed, r.outcome.value) for r in rows) == [
        ("chain", 0, "solved"), ("chain", 1, "timeout"), ("swap", 0, "solved"), ("swap", 1, "timeout")]
    assert {r.host for r in rows} == {"127.0.0.1"} and all(r.error == "killed after 9 s" for r in rows if not r.ok)
