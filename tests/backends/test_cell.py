"""One registry makes every cell; every cell's arm is inside the fence; a case or goal for
another table is refused before anything moves."""
from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_scene, obj, rect
from remp_robot.backends.cell import Cell, SimulatedCell, Table, cell_names, make_cell, register_cell, true_world
from remp_robot.backends.commands import MoveJoints, MoveLinear, Status
from remp_robot.backends.interfaces import BackendError
from remp_robot.backends.safety import SafeRobot
from remp_robot.config import Config, with_overrides
from remp_robot.errors import ConfigError, InputError
from remp_robot.execution.survey import go_to_survey


def _scene(width: float = 0.78, depth: float = 0.52):
    return make_scene(obj("a", rect(0.08, 0.06), [0.30, 0.25, 0.0], [0.50, 0.25, 0.0]), width=width, depth=depth)


def test_the_registry_makes_the_sim_and_ur_cells_with_the_same_parts():
    cfg = Config()
    sim = make_cell("sim", cfg, scene=_scene())
    ur = make_cell("ur", cfg, host="10.0.0.2")
    for cell in (sim, ur, make_cell("ur", cfg, host="10.0.0.2", dry_run=True)):
        assert isinstance(cell, Cell)
        assert isinstance(cell.robot, SafeRobot) and cell.robot.fence is cell.fence
        assert cell.table == Table(0.78, 0.52, tuple(cfg.cell.workspace_in_base))
        assert cell.model.tcp_length_m == cfg.cell.tcp_length_m
    assert {"sim", "ur"} <= set(cell_names())
    with pytest.raises(InputError, match="unknown backend 'nope' \\(valid: "):
        make_cell("nope", cfg)
    with pytest.raises(InputError, match="needs a case"):
        make_cell("sim", cfg)
    with pytest.raises(ConfigError, match="robot's address"):
        make_cell("ur", cfg)


def test_a_new_backend_registers_by_name():
    made = []
    register_cell("fake-test", lambda cfg, opts: made.append(opts.host) or "a cell")
    assert make_cell("fake-test", Config(), host="h") == "a cell" and made == ["h"]


def test_a_case_for_another_table_is_refused_before_the_cell_exists():
    with pytest.raises(InputError, match=r"is for a 1 x 0.6 m table, the cell's is 0.78 x 0.52 m "
                                         r"\(cell.workspace_size_m\): nothing moved"):
        make_cell("sim", Config(), scene=_scene(1.0, 0.6))
    cfg = with_overrides(Config(), {"cell": {"workspace_size_m": [1.0, 0.6]}})
    assert make_cell("sim", cfg, scene=_scene(1.0, 0.6)).table.width_m == 1.0


def test_the_sim_arm_is_fenced_a_low_fence_refuses_the_survey_before_moving():
    cfg = with_overrides(Config(), {"cell": {"fence_max_z_m": 0.2}})
    with make_cell("sim", cfg, scene=_scene()) as cell:
        q0 = cell.robot.state().q
        res = go_to_survey(cell.robot, cfg, cell.table.workspace)
        assert res.status is Status.FENCE
        assert res.message.startswith("refused by the safety fence: ")
        assert "z max face" in res.message and res.message.endswith("nothing was sent")
        assert np.allclose(cell.robot.state().q, q0)  # nothing moved
        # the default fence lets the same survey through
    with make_cell("sim", Config(), scene=_scene()) as cell:
        assert go_to_survey(cell.robot, Config(), cell.table.workspace).ok


def test_a_dry_run_cell_records_inside_the_same_fence_and_moves_nothing():
    cfg = Config()
    with make_cell("sim", cfg, scene=_scene(), dry_run=True) as cell:
        sim = cell.inner
        tcp0 = sim.robot.state().tcp_pose_in_base
        assert np.allclose(cell.robot.state().tcp_pose_in_base, tcp0)  # starts where the arm stands
        assert cell.robot.move_joints(MoveJoints(tuple(cfg.cell.survey_q))).ok
        up = tuple(tcp0[:2]) + (1.5,) + tuple(tcp0[3:])
        assert cell.robot.move_linear(MoveLinear((up,))).status is Status.FENCE
        assert len(cell.arm.commands) == 1
        assert np.allclose(sim.robot.state().tcp_pose_in_base, tcp0, atol=1e-6)  # the sim arm never moved


def test_only_a_connected_sim_cell_offers_its_true_world():
    cfg = Config()
    sim = make_cell("sim", cfg, scene=_scene())
    assert isinstance(sim, SimulatedCell) and not isinstance(make_cell("ur", cfg, host="10.0.0.2"), SimulatedCell)
    with pytest.raises(BackendError, match="no simulated world"):
        true_world(sim)  # not connected yet
    with sim as cell:
        world = true_world(cell)
        assert np.allclose(world.state()[0], [0.30, 0.25, 0.0], atol=1e-3) and world.time_s >= 0.0
    with pytest.raises(BackendError, match=r"the ur \(dry run\) cell has no simulated world"):
        true_world(make_cell("ur", cfg, host="10.0.0.2", dry_run=True))
