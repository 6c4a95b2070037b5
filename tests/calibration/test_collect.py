"""Calibration runs on a cell (calibration/collect.py): the lab path of `calibrate table`
through the same collection as the sim's, with a sim cell standing in for the lab cell."""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

import remp_robot.cli.calibrate_cmd  # noqa: F401  (registers `calibrate` on the app)
from remp_robot.calibration.board import BoardSpec, board_on_table
from remp_robot.calibration.collect import collect_on_cell, empty_scene
from remp_robot.calibration.table import table_error
from remp_robot.cli.main import app
from remp_robot.config import Config

# The board's origin corner where a 7 x 5 board of 4 cm squares lies centred on the 0.78 x 0.52 m table.
BOARD_AT = "0.25,0.36,0"


class _StandIn:
    """The sim cell with the board on its table, opened where the lab cell would be."""

    def __init__(self, cfg: Config):
        from remp_robot.backends.cell import make_cell
        from remp_robot.calibration.sim_board import add_board

        self.cell = make_cell("sim", cfg, scene=empty_scene(cfg), seed=0).connect()
        add_board(self.cell.world, BoardSpec(), board_on_table(0.25, 0.36, 0.0))
        self.opened, self.closed = [], 0
        self.robot, self.camera, self.fence = self.cell.robot, self.cell.camera, self.cell.fence

    def describe(self) -> str:
        return "the stand-in lab cell"

    def disconnect(self) -> None:
        self.closed += 1
        self.cell.disconnect()


def test_table_on_the_lab_backend_collects_views_of_the_board(monkeypatch, tmp_path):
    cells: list[_StandIn] = []

    def open_cell(backend, cfg, **options):
        assert backend == "ur" and options == {"host": "10.0.0.2"}
        cells.append(_StandIn(cfg))
        return cells[-1]

    monkeypatch.setattr("remp_robot.cli.cell.open_cell", open_cell)
    out = tmp_path / "t.yaml"
    res = CliRunner().invoke(app, ["calibrate", "table", "--backend", "ur", "--robot-ip", "10.0.0.2", "--yes",
                                   "--board-at", BOARD_AT, "--poses", "4", "--out", str(out), "--json"])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    got = json.loads(res.stdout)
    assert got["backend"] == "ur" and got["source"] == "board" and got["n"] >= 3, got
    assert "ground_truth_error_m" not in got  # the lab path has no truth to compare with
    assert "About to visit 4 calibration poses over the board with the stand-in lab cell" in res.stderr
    assert len(cells) == 1 and cells[0].closed == 1
    em, er = table_error(got["workspace_in_base"], Config().cell.workspace_in_base)
    assert em < 0.002 and er < math.radians(0.5), (em, er)
    assert "lab cell, board views" in out.read_text()


def test_table_on_the_lab_backend_needs_the_board_place(monkeypatch, tmp_path):
    monkeypatch.setattr("remp_robot.cli.cell.open_cell", pytest.fail)
    res = CliRunner().invoke(app, ["calibrate", "table", "--backend", "ur", "--out", str(tmp_path / "t.yaml")])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.strip().splitlines() == [
        "remp-robot: error: --backend ur: give --board-at X,Y,YAW (where the board's origin corner lies on the table)"]


def test_an_interrupt_during_the_collection_stops_the_arm():
    calls = []

    class Robot:
        def move_linear(self, command):
            calls.append("move")
            raise KeyboardInterrupt

        def stop(self):
            calls.append("stop")

    cfg = Config()
    cell = SimpleNamespace(robot=Robot(), camera=None)
    board = board_on_table(0.25, 0.36, 0.0)
    with pytest.raises(KeyboardInterrupt):
        collect_on_cell(cell, cfg, BoardSpec(), board, 4, before_motion=lambda n: calls.append(f"confirm {n}"))
    assert calls == ["confirm 4", "move", "stop"]
