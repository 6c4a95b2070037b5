"""The benchmark: one row per run whatever happens, checked plans, tables, CLI contract."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from remp_robot.bench.runner import (
    BenchOptions, Status, collect_cases, natural_key, read_runs, run_bench, run_one,
)
from remp_robot.bench.table import summarize, summary_markdown
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.planning import api

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])


# ----------------------------------------------------------------------- test planners
@api.register("t-direct")
def _direct(scene: Scene, cfg: Config, opts: api.PlanOptions) -> Plan:
    """Move objects straight to their goals while that is valid; unsolved when stuck."""
    model = CollisionModel(scene, Rules.formats())
    state = scene.start_state
    actions: list[Action] = []
    progress = True
    while progress:
        progress = False
        for i, o in enumerate(scene.objects):
            if model.at_goal(i, state[i]):
                continue
            path = np.array([state[i], o.goal])
            if o.primitive is Primitive.PICK_PLACE and model.pose_valid(state, i, o.goal):
                actions.append(Action(o.id, Primitive.PICK_PLACE, path))
            elif model.path_valid(state, i, path):
                actions.append(Action(o.id, Primitive.PUSH, path))
            else:
                continue
            state[i] = o.goal
            progress = True
    return Plan(scene.name, "t-direct", bool(model.at_goal_mask(state).all()), actions, plan_time_s=0.01)


@api.register("t-sleep")
def _sleep(scene, cfg, opts):
    # A worker of its own, as real planners have: the bench must kill it too.
    worker = subprocess.Popen(["sleep", "60"])
    Path(os.environ["T_WORKER_PID_FILE"]).write_text(str(worker.pid))
    time.sleep(60)


@api.register("t-crash")
def _crash(scene, cfg, opts):
    raise RuntimeError("boom")


@api.register("t-die")
def _die(scene, cfg, opts):
    os._exit(7)


@api.register("t-invalid")
def _invalid(scene, cfg, opts):
    """Puts o0 on top of o1 and claims success."""
    o0, o1 = scene.objects[0], scene.objects[1]
    return Plan(scene.name, "t-invalid", True, [Action(o0.id, Primitive.PICK_PLACE, np.array([o0.start, o1.start]))])


@pytest.fixture(autouse=True)
def _only_test_planners(monkeypatch):
    # These tests use the planners above; keep them independent of the real planners'
    # modules (which may be mid-change).
    monkeypatch.setattr(api, "_load_builtin", lambda: None)


def _scene(name: str, *moves) -> Scene:
    objs = tuple(
        ObjectSpec(f"o{k}", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([*s, 0.0]), np.array([*g, 0.0]))
        for k, (s, g) in enumerate(moves)
    )
    return Scene(name, Workspace(0.78, 0.52), objs)


@pytest.fixture
def case_dir(tmp_path) -> Path:
    d = tmp_path / "cases"
    # chain: o1 must go first, then o0 (2 actions, bound 2); swap: a cycle, t-direct is stuck.
    write_json(d / "chain.json", scene_to_dict(_scene("chain", ((0.2, 0.2), (0.4, 0.2)), ((0.4, 0.2), (0.6, 0.2)))))
    write_json(d / "swap.json", scene_to_dict(_scene("swap", ((0.2, 0.3), (0.5, 0.3)), ((0.5, 0.3), (0.2, 0.3)))))
    return d


def _case(case_dir: Path, name: str):
    return next(c for c in collect_cases([case_dir]) if c.name == name)


# ----------------------------------------------------------------------- runner
def test_runs_rows_plans_and_row_file(case_dir, tmp_path):
    cases = collect_cases([case_dir])
    assert [c.name for c in cases] == ["chain", "swap"]
    assert [c.lower_bound for c in cases] == [2, 3]
    out = tmp_path / "out"
    rows = run_bench(cases, BenchOptions(("t-direct",), trials=2, seed=5), Config(), out)
    assert [(r.case, r.seed, r.status) for r in rows] == [
        ("chain", 5, "solved"), ("chain", 6, "solved"), ("swap", 5, "unsolved"), ("swap", 6, "unsolved")]
    chain = rows[0]
    assert chain.valid and chain.solved and chain.actions == 2 and chain.actions_over_bound == 1.0
    assert chain.robot_time_s > 0
    assert rows[2].valid and not rows[2].solved and rows[2].actions == 0
    for r in rows:
        assert Path(r.plan_path) == out / "plans" / "t-direct" / f"{r.case}.s{r.seed}.json"
        assert json.loads(Path(r.plan_path).read_text())["format"] == "remp-plan/1"
    lines = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert len(lines) == 4
    assert {"format", "bench", "case", "planner", "seed", "outcome", "figures", "settings", "commit", "machine",
            "command"} <= set(lines[0])
    assert {"valid", "actions", "lower_bound", "actions_over_bound", "plan_time_s", "robot_time_s"} <= set(
        lines[0]["figures"])
    assert lines[0]["bench"] == "plan" and lines[0]["outcome"] == "solved" and lines[0]["machine"]
    back = read_runs(out)
    assert [(r.case, r.status, r.actions, r.solved) for r in back] == [(r.case, r.status, r.actions, r.solved) for r in rows]


def test_timeout_is_a_row_and_kills_the_workers(case_dir, tmp_path, monkeypatch):
    pid_file = tmp_path / "worker.pid"
    monkeypatch.setenv("T_WORKER_PID_FILE", str(pid_file))
    opts = BenchOptions(("t-sleep",), hard_limit_s=1.0)
    t0 = time.monotonic()
    row = run_one(_case(case_dir, "chain"), "t-sleep", 0, 0, Config(), opts, tmp_path / "out")
    assert time.monotonic() - t0 < 8
    assert row.status == Status.TIMEOUT.value and not row.solved and row.valid is None
    assert 1.0 <= row.wall_s < 3.0 and row.plan_time_s == row.wall_s
    assert row.plan_path == "" and "killed" in row.error
    worker = int(pid_file.read_text())
    deadline = time.monotonic() + 3
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker)


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie is dead, awaiting its reaper


@pytest.mark.parametrize("planner, error", [("t-crash", "RuntimeError: boom"), ("t-die", "exit code 7")])
def test_crash_is_a_row(case_dir, tmp_path, planner, error):
    row = run_one(_case(case_dir, "chain"), planner, 0, 3, Config(), BenchOptions((planner,)), tmp_path)
    assert row.status == Status.CRASHED.value and not row.solved
    assert error in row.error
    assert row.case == "chain" and row.seed == 3 and row.lower_bound == 2


def test_invalid_plan_counts_as_failed(case_dir, tmp_path, caplog):
    row = run_one(_case(case_dir, "chain"), "t-invalid", 0, 0, Config(), BenchOptions(("t-invalid",)), tmp_path)
    assert row.status == Status.INVALID.value
    assert row.valid is False and row.solved is False
    assert "hits 'o1'" in row.error
    assert Path(row.plan_path).exists()
    assert any("INVALID" in m for m in caplog.messages)


def test_collect_cases_skips_other_documents_and_rejects_duplicates(case_dir, tmp_path):
    write_json(case_dir / "a-plan.json", {"format": "remp-plan/1", "actions": []})
    assert [c.name for c in collect_cases([case_dir])] == ["chain", "swap"]
    with pytest.raises(InputError):
        collect_cases([case_dir / "a-plan.json"])  # named explicitly: must be a case
    with pytest.raises(InputError, match="two cases named"):
        collect_cases([case_dir, case_dir / "chain.json"])
    with pytest.raises(InputError):
        collect_cases([tmp_path / "missing"])


def test_natural_case_order():
    names = ["r.4.1", "10.1", "4.10", "gen-8.1", "4.2", "gen-10.1"]
    assert sorted(names, key=natural_key) == ["4.2", "4.10", "10.1", "gen-8.1", "gen-10.1", "r.4.1"]


# ----------------------------------------------------------------------- tables
def test_summary_means_over_solved_and_times_over_all(case_dir, tmp_path):
    cases = collect_cases([case_dir])
    rows = run_bench(cases, BenchOptions(("t-direct", "t-crash"), trials=1), Config(), tmp_path)
    s = summarize(rows)
    d = s["t-direct"]
    assert (d.runs, d.solved, d.unsolved, d.completion) == (2, 1, 1, 0.5)
    assert d.actions_mean == 2 and d.actions_over_bound == 1.0
    assert d.robot_time_mean_s == rows[0].robot_time_s
    assert d.plan_time_mean_s == pytest.approx(0.01)
    c = s["t-crash"]
    assert (c.crashed, c.completion, c.actions_mean, c.robot_time_mean_s) == (2, 0.0, None, None)
    assert c.plan_time_median_s is not None  # crashed runs count with their wall time
    md = summary_markdown(rows)
    assert "## Table I" in md and "## Per case" in md and "| chain |" in md and "RuntimeError" in md


# ----------------------------------------------------------------------- CLI
def _invoke(args: list[str]):
    from typer.testing import CliRunner

    from remp_robot.cli.main import _register, app

    _register()
    return CliRunner().invoke(app, args)


def test_cli_bench_json_and_outputs(case_dir, tmp_path):
    out = tmp_path / "b"
    res = _invoke(["bench", str(case_dir), "--planner", "t-direct", "--trials", "2", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    payload = json.loads(res.stdout)
    stats = payload["planners"]["t-direct"]
    for key in ("completion", "actions_mean", "actions_over_bound", "plan_time_mean_s", "plan_time_median_s",
                "robot_time_mean_s"):
        assert key in stats
    assert stats["completion"] == 0.5 and stats["actions_mean"] == 2.0
    assert payload["optimum"] == {"chain": "optimal", "swap": "gap"}  # t-direct: chain at its bound, swap unsolved
    for f in ("rows.jsonl", "summary.md", "fig4.png"):
        assert (out / f).stat().st_size > 0
    assert (out / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((out / "plans" / "t-direct").glob("*.json"))) == 4


def test_cli_bench_exit_1_on_crash_or_invalid(case_dir, tmp_path):
    res = _invoke(["bench", str(case_dir / "chain.json"), "--planner", "t-direct", "--planner", "t-invalid",
                   "--trials", "1", "--out", str(tmp_path / "b"), "--json"])
    assert res.exit_code == 1
    payload = json.loads(res.stdout)
    assert payload["invalid"] == 1 and payload["planners"]["t-invalid"]["completion"] == 0.0
    res = _invoke(["bench", str(case_dir / "chain.json"), "--planner", "t-crash", "--trials", "1",
                   "--out", str(tmp_path / "c"), "--json"])
    assert res.exit_code == 1 and json.loads(res.stdout)["crashed"] == 1


def test_cli_bench_timeout_is_exit_0(case_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("T_WORKER_PID_FILE", str(tmp_path / "w.pid"))
    res = _invoke(["bench", str(case_dir / "chain.json"), "--planner", "t-sleep", "--trials", "1",
                   "--hard-limit", "0.5", "--out", str(tmp_path / "b"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["planners"]["t-sleep"]["completion"] == 0.0
    assert read_runs(tmp_path / "b")[0].status == "timeout"


@pytest.mark.parametrize("args", [
    ["--planner", "no-such-planner"],
    ["--planner", "t-direct", "--trials", "0"],
    ["--planner", "t-direct", "--set", "geometry.no_such_key=1"],
])
def test_cli_bench_bad_input_is_exit_2(case_dir, tmp_path, args):
    res = _invoke(["bench", str(case_dir), *args, "--out", str(tmp_path / "b"), "--json"])
    assert res.exit_code == 2
    assert res.stdout == ""


def test_cli_bench_missing_case_is_exit_2(tmp_path):
    res = _invoke(["bench", str(tmp_path / "nope.json"), "--planner", "t-direct", "--out", str(tmp_path / "b")])
    assert res.exit_code == 2


_CHATTY = """
import sys
from remp_robot.planning import api
api._load_builtin = lambda: None
from remp_robot.model.plan import Plan

@api.register("t-chatty")
def chatty(scene, cfg, opts):
    print("planner noise on stdout")
    sys.stdout.flush()
    return Plan(scene.name, "t-chatty", False, [])

from remp_robot.cli.main import main
sys.argv = ["remp-robot", *sys.argv[1:]]
main()
"""


def test_cli_bench_stdout_is_one_json_object_even_if_the_planner_prints(case_dir, tmp_path):
    import sys

    res = subprocess.run([sys.executable, "-c", _CHATTY, "bench", str(case_dir / "chain.json"), "--planner",
                          "t-chatty", "--trials", "1", "--out", str(tmp_path / "b"), "--json"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    payload = json.loads(res.stdout)  # nothing else on stdout
    assert payload["planners"]["t-chatty"]["completion"] == 0.0
    assert "planner noise" in res.stderr


_HOLDING_BENCH = """
import sys, tests.bench.planners
from remp_robot.cli.main import main
sys.argv = ["remp-robot", *sys.argv[1:]]
main()
"""


def test_cli_bench_sigterm_stops_like_ctrl_c(case_dir, tmp_path):
    """SIGTERM (a batch system's stop): finished rows kept, the running run killed whole, exit 143."""
    from tests.bench.planners import wait_dead, wait_note

    notes = tmp_path / "notes"
    notes.mkdir()
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "b"
    bench = subprocess.Popen(
        [sys.executable, "-c", _HOLDING_BENCH, "bench", str(case_dir / "chain.json"), "--planner", "tr-direct",
         "--planner", "tr-hold", "--trials", "1", "--out", str(out), "--json"],
        cwd=root, env={**os.environ, "PYTHONPATH": str(root), "T_RUN_DIR": str(notes)},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        note = wait_note(notes, "hold-chain-s0", 60)
        bench.terminate()
        _, err = bench.communicate(timeout=30)
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.communicate(timeout=10)
    assert bench.returncode == 143, err[-2000:]
    assert "--resume" in err
    assert [(r.planner, r.status) for r in read_runs(out)] == [("tr-direct", "solved")]
    assert wait_dead([note["pid"], note["worker"]]) == []
