"""rows.jsonl as written row by row, its schema, and resuming a benchmark folder."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from remp_robot.bench.rows import RowSink, RunRow, check_settings, read_runs
from remp_robot.errors import InputError
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.planning import api

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])


def _row(case: str, seed: int, status: str = "solved") -> RunRow:
    return RunRow(case, "p", seed, seed, status, status == "solved", True, 2, 0, 2, 1.0, 0.5, 0.6, 10.0, 10.0, 2,
                  f"plans/p/{case}.s{seed}.json", "")


def test_rows_are_on_disk_as_soon_as_written(tmp_path):
    sink = RowSink(tmp_path)
    sink.write(_row("a", 0))
    assert [r.case for r in read_runs(tmp_path)] == ["a"]  # before close: flushed
    sink.write(_row("b", 1, "timeout"))
    sink.close()
    back = read_runs(tmp_path)
    assert [(r.case, r.seed, r.status, r.solved) for r in back] == [("a", 0, "solved", True), ("b", 1, "timeout", False)]


def test_resume_keeps_rows_drops_a_cut_line_and_appends(tmp_path):
    with RowSink(tmp_path) as sink:
        sink.write(_row("a", 0))
        sink.write(_row("b", 0))
    path = tmp_path / "rows.jsonl"
    path.write_bytes(path.read_bytes() + b'{"format": "remp-bench-row/1", "bench": "pl')  # a kill mid-line
    with RowSink(tmp_path, resume=True) as sink:
        assert sink.done == {("a", "p", 0), ("b", "p", 0)}
        sink.write(_row("c", 0))
    assert [r.case for r in read_runs(path)] == ["a", "b", "c"]
    assert all(line.startswith("{") and line.endswith("}") for line in path.read_text().splitlines())


def test_not_resuming_starts_a_new_file(tmp_path):
    with RowSink(tmp_path) as sink:
        sink.write(_row("a", 0))
    with RowSink(tmp_path) as sink:
        assert sink.previous == []
    assert read_runs(tmp_path) == []


def test_resume_refuses_other_settings(tmp_path):
    check_settings(tmp_path, {"budget_s": 10.0, "config": {"pmmr": {"max_depth": None}}}, resume=False)
    check_settings(tmp_path, {"budget_s": 10.0, "config": {"pmmr": {"max_depth": None}}}, resume=True)
    with pytest.raises(InputError, match=r"pmmr\.max_depth: None then, 3 now"):
        check_settings(tmp_path, {"budget_s": 10.0, "config": {"pmmr": {"max_depth": 3}}}, resume=True)
    check_settings(tmp_path, {"budget_s": 20.0}, resume=False)  # a new benchmark may reuse the folder
    assert json.loads((tmp_path / "bench.json").read_text()) == {"budget_s": 20.0}


# ----------------------------------------------------------------------- the CLI, locally
@pytest.fixture(autouse=True)
def _only_test_planners(monkeypatch):
    monkeypatch.setattr(api, "_load_builtin", lambda: None)
    import tests.bench.planners  # noqa: F401 - registers tr-direct


def _invoke(args: list[str]):
    from typer.testing import CliRunner

    from remp_robot.cli.main import _register, app

    _register()
    return CliRunner().invoke(app, args)


def test_cli_resume_runs_only_what_is_missing(tmp_path):
    cases = tmp_path / "cases"
    objs = (ObjectSpec("o0", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([0.2, 0.2, 0.0]), np.array([0.4, 0.2, 0.0])),)
    for name in ("a", "b"):
        write_json(cases / f"{name}.json", scene_to_dict(Scene(name, Workspace(0.78, 0.52), objs)))
    out = tmp_path / "b"
    res = _invoke(["bench", str(cases / "a.json"), "--planner", "tr-direct", "--trials", "2", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    first = read_runs(out)
    res = _invoke(["bench", str(cases), "--planner", "tr-direct", "--trials", "2", "--resume", str(out), "--json"])
    assert res.exit_code == 0, res.output
    rows = read_runs(out)
    assert rows[:2] == first  # kept as they were
    assert sorted((r.case, r.seed) for r in rows[2:]) == [("b", 0), ("b", 1)]
    assert json.loads(res.stdout)["runs"] == 4
    summary = (out / "summary.md").read_text()
    assert "| a |" in summary and "| b |" in summary
    # Other settings: refused, nothing run.
    res = _invoke(["bench", str(cases), "--planner", "tr-direct", "--trials", "3", "--budget", "5",
                   "--resume", str(out), "--json"])
    assert res.exit_code == 2 and len(read_runs(out)) == 4


@pytest.mark.parametrize("args, message", [
    (["--resume", "{tmp}/nowhere"], "no rows.jsonl there"),
    (["--out", "{tmp}/x", "--resume", "{tmp}/y"], "give one folder"),
    ([], "missing --out DIR"),
])
def test_cli_resume_bad_input_is_exit_2(tmp_path, args, message, capfd):
    cases = tmp_path / "cases"
    objs = (ObjectSpec("o0", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([0.2, 0.2, 0.0]), np.array([0.4, 0.2, 0.0])),)
    write_json(cases / "a.json", scene_to_dict(Scene("a", Workspace(0.78, 0.52), objs)))
    res = _invoke(["bench", str(cases), "--planner", "tr-direct", *[a.format(tmp=tmp_path) for a in args]])
    assert res.exit_code == 2
    assert message in res.output + capfd.readouterr().err
