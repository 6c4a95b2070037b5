"""Hand-eye and table calibration: the board in the sim, the solves, the CLI (issue 6)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import remp_robot.cli.calibrate_cmd  # noqa: F401  (registers `calibrate` on the app)
from remp_robot.calibration.board import BoardDetector, BoardSpec, default_board_pose
from remp_robot.calibration.hand_eye import METHODS, ax_xb_residual, load_data, pose_error
from remp_robot.calibration.poses import calibration_poses
from remp_robot.calibration.collect import empty_scene
from remp_robot.calibration.sim_board import add_board
from remp_robot.calibration.table import table_error, workspace_from_points
from remp_robot.cli.main import app
from remp_robot.config import Config, load_config
from remp_robot.errors import InputError
from remp_robot.model.frame import Frame
from remp_robot.model.transform import invert, make_T, pose6_to_T, rot_x, rot_y, rot_z, xyzyaw_to_T

TARGET_M, TARGET_RAD = 0.002, math.radians(0.5)   # the target for the hand-eye
N_POSES = "8"
# A mounting guess 2.6 cm and ~5 deg away from the sim's true one.
WRONG_MOUNT = [0.015, 0.07, 0.045, -0.33, 0.22, 1.50]

_runner = CliRunner()


def _invoke(args):
    return _runner.invoke(app, args)


def _json(res) -> dict:
    assert res.exit_code == 0, (res.exit_code, res.stderr)
    lines = res.stdout.splitlines()
    assert len(lines) == 1, res.stdout
    return json.loads(lines[0])


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    """One sim hand-eye calibration through the CLI, its data saved."""
    d = tmp_path_factory.mktemp("handeye")
    out, data = d / "hand_eye.yaml", d / "data"
    res = _invoke(["calibrate", "hand-eye", "--backend", "sim", "--poses", N_POSES, "--out", str(out),
                   "--save-dir", str(data), "--json"])
    return _json(res), out, data


def test_board_in_the_sim_is_detected_at_its_true_pose():
    """The textured board renders the right way round (a mirrored texture is not
    detected at all) and where the sim put it."""
    from remp_robot.backends.sim.cell import SimCell

    cfg = Config()
    scene = empty_scene()
    spec = BoardSpec()
    with SimCell(scene, cfg) as cell:
        T_board = default_board_pose(spec, scene.workspace)
        add_board(cell.world, spec, T_board)
        det = BoardDetector(spec)
        R = rot_x(0.3) @ rot_y(-0.2) @ np.diag([1.0, -1.0, -1.0]) @ rot_z(0.5)
        centre = np.array([scene.workspace.width / 2, scene.workspace.depth / 2, 0.0])
        T_cam = make_T(R, centre - R[:, 2] * 0.38)
        color, z = cell.camera.render(T_cam)
    frame = Frame(color, np.zeros(z.shape, np.uint16), 1e-4, cell.camera.intrinsics, 0.0, "test")
    seen = det.detect(frame)
    assert seen.ok, seen.reason
    assert seen.n_corners == (spec.squares[0] - 1) * (spec.squares[1] - 1)
    em, er = pose_error(seen.T_board_in_camera, invert(T_cam) @ T_board)
    assert em < 1e-3 and er < math.radians(0.2), (em, er)
    # A grey image has no board: None with a reason.
    blank = Frame(np.full_like(color, 128), frame.depth_raw, 1e-4, frame.intrinsics, 0.0, "test")
    miss = det.detect(blank)
    assert not miss.ok and "corners" in miss.reason


def test_generated_poses_vary_on_both_axes_and_keep_the_board_in_view():
    cfg = Config()
    spec = BoardSpec()
    T_board = default_board_pose(spec, empty_scene().workspace)
    poses = calibration_poses(cfg, spec, T_board, 8)
    assert len(poses) == 8
    tilts = np.array([[v.tilt_x_rad, v.tilt_y_rad] for _, v in poses])
    assert np.all(np.abs(tilts) >= math.radians(10) - 1e-9) and np.all(np.abs(tilts) <= math.radians(30) + 1e-9)
    assert set(map(tuple, np.sign(tilts).astype(int))) == {(1, 1), (-1, -1), (1, -1), (-1, 1)}
    # Every pose points the (configured) camera at the board.
    for tcp, _ in poses:
        T_cam_ws = (invert(xyzyaw_to_T(*cfg.cell.workspace_in_base)) @ pose6_to_T(tcp)
                    @ invert(make_T(None, [0, 0, cfg.cell.tcp_length_m])) @ pose6_to_T(cfg.cell.camera_in_flange))
        w, h = spec.size_m
        to_centre = (T_board @ [w / 2, h / 2, 0.0, 1.0])[:3] - T_cam_ws[:3, 3]
        assert 0.3 < np.linalg.norm(to_centre) < 0.46
        assert T_cam_ws[:3, 2] @ to_centre / np.linalg.norm(to_centre) > 1 - 1e-9


def test_hand_eye_in_sim_recovers_the_true_mounting(sim_run):
    out, path, data = sim_run
    for key in ("residual", "ground_truth_error_m", "ground_truth_error_rad", "method"):
        assert key in out
    assert out["method"] in METHODS and set(out["methods"]) == set(METHODS)
    assert out["ground_truth_error_m"] < TARGET_M and out["ground_truth_error_rad"] < TARGET_RAD, out
    assert 0.0 < out["residual"] < 0.002
    # The chosen method is the one with the smallest residual.
    assert out["residual"] == min(m["residual_m"] for m in out["methods"].values())
    assert out["views_used"] >= 6
    # The YAML is a config fragment the loader takes, holding the result.
    cfg = load_config(path)
    assert np.allclose(cfg.cell.camera_in_flange, out["camera_in_flange"], atol=1e-6)
    assert "residual" in path.read_text()


def test_hand_eye_does_not_come_from_the_config(tmp_path):
    res = _invoke(["calibrate", "hand-eye", "--poses", N_POSES, "--out", str(tmp_path / "he.yaml"), "--json",
                   "--set", f"cell.camera_in_flange={WRONG_MOUNT}"])
    out = _json(res)
    assert out["ground_truth_error_m"] < TARGET_M and out["ground_truth_error_rad"] < TARGET_RAD, out
    em, er = pose_error(pose6_to_T(out["camera_in_flange"]), pose6_to_T(WRONG_MOUNT))
    assert em > 0.02 and er > math.radians(3)


def test_resolving_saved_data_gives_the_same_answer(sim_run, tmp_path):
    out, _, data_dir = sim_run
    data = load_data(data_dir)
    assert len(data.views) == out["views_given"]
    assert data.views[0].frame.color.shape == (720, 1280, 3)
    again = _json(_invoke(["calibrate", "hand-eye", "--from-dir", str(data_dir), "--out", str(tmp_path / "h.yaml"),
                           "--json"]))
    assert again["method"] == out["method"]
    assert np.allclose(again["camera_in_flange"], out["camera_in_flange"], atol=1e-9)
    assert again["ground_truth_error_m"] == pytest.approx(out["ground_truth_error_m"], abs=1e-9)


def test_table_from_the_board_views_of_the_saved_data(sim_run, tmp_path):
    _, _, data_dir = sim_run
    out = _json(_invoke(["calibrate", "table", "--from-dir", str(data_dir), "--out", str(tmp_path / "t.yaml"),
                         "--json"]))
    assert out["source"] == "board" and out["n"] >= 6
    assert out["ground_truth_error_m"] < 0.002 and out["ground_truth_error_rad"] < math.radians(0.5), out
    cfg = load_config(tmp_path / "t.yaml")
    assert np.allclose(cfg.cell.workspace_in_base, out["workspace_in_base"], atol=1e-6)


def test_ax_xb_residual_is_zero_for_consistent_motions_only():
    rng = np.random.default_rng(1)
    X = pose6_to_T([0.01, 0.08, 0.03, -0.27, 0.27, 1.55])
    board_in_base = xyzyaw_to_T(0.4, 0.2, 0.0, 0.3)
    F = [pose6_to_T(np.r_[rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3)]) for _ in range(5)]
    C = [invert(X) @ invert(f) @ board_in_base for f in F]
    rt, rr = ax_xb_residual(F, C, X)
    assert rt < 1e-12 and rr < 1e-6
    X_off = X @ make_T(rot_z(0.01), [0.002, 0, 0])
    rt2, rr2 = ax_xb_residual(F, C, X_off)
    assert rt2 > 1e-4 and rr2 > 1e-3


def test_three_point_table_solve_on_numbers():
    x, y, z, yaw = 0.41, -0.23, 0.012, 3.0
    T = xyzyaw_to_T(x, y, z, yaw)

    def pt(px, py):
        return (T @ [px, py, 0.0, 1.0])[:3]

    r = workspace_from_points(pt(0, 0), pt(0.5, 0), pt(0.2, 0.3))
    assert np.allclose(r.workspace_in_base, (x, y, z, yaw), atol=1e-9)
    assert r.tilt_rad < 1e-9
    assert table_error(r.workspace_in_base, (x, y, z, yaw - 2 * math.pi)) == pytest.approx((0.0, 0.0), abs=1e-9)
    # A table tilted by 1 deg about its x axis: the tilt is reported, the yaw kept.
    Tt = T @ make_T(rot_x(math.radians(1.0)))
    p = [(Tt @ [a, b, 0.0, 1.0])[:3] for a, b in ((0, 0), (0.5, 0), (0.1, 0.3))]
    rt = workspace_from_points(*p)
    assert rt.tilt_rad == pytest.approx(math.radians(1.0), abs=1e-9)
    assert rt.workspace_in_base[3] == pytest.approx(yaw, abs=1e-9)
    # Bad teaching: on one line, too close, third point on the -y side.
    with pytest.raises(InputError, match="one line"):
        workspace_from_points(pt(0, 0), pt(0.5, 0), pt(0.25, 0.0001))
    with pytest.raises(InputError, match="at least"):
        workspace_from_points(pt(0, 0), pt(0.005, 0), pt(0.2, 0.3))
    with pytest.raises(InputError, match="-y side"):
        workspace_from_points(pt(0, 0), pt(0.5, 0), pt(0.2, -0.3))


def test_table_cli_from_three_points(tmp_path):
    T = xyzyaw_to_T(0.39, -0.24, 0.0, math.pi)
    pts = [",".join(f"{v:.6f}" for v in (T @ [a, b, 0, 1])[:3]) for a, b in ((0, 0), (0.6, 0), (0.3, 0.4))]
    out = _json(_invoke(["calibrate", "table", "--point", pts[0], "--point", pts[1], "--point", pts[2],
                         "--out", str(tmp_path / "t.yaml"), "--json"]))
    assert out["source"] == "points"
    assert table_error(out["workspace_in_base"], (0.39, -0.24, 0.0, math.pi)) == pytest.approx((0, 0), abs=1e-5)
    assert load_config(tmp_path / "t.yaml").cell.workspace_in_base == pytest.approx(out["workspace_in_base"], abs=1e-6)


@pytest.mark.parametrize("args", [
    ["calibrate", "hand-eye", "--from-dir", "{tmp}/missing", "--json"],
    ["calibrate", "hand-eye", "--from-dir", "{tmp}/empty", "--json"],
    ["calibrate", "hand-eye", "--from-dir", "{tmp}/noviews", "--json"],
    ["calibrate", "table", "--from-dir", "{tmp}/empty", "--json"],
    ["calibrate", "hand-eye", "--backend", "ur", "--json"],
    ["calibrate", "table", "--point", "0,0,0", "--point", "0.3,0,0", "--json"],
    ["calibrate", "table", "--point", "0,0,0", "--point", "0.3,0,0", "--point", "0.3,zero,0", "--json"],
])
def test_bad_input_exits_2_with_one_line(tmp_path, args):
    (tmp_path / "empty").mkdir()
    (tmp_path / "noviews").mkdir()
    (tmp_path / "noviews" / "handeye.json").write_text(json.dumps({
        "format": "remp-handeye-data/1", "board": BoardSpec().to_dict(), "tcp_length_m": 0.16, "views": []}))
    res = _invoke([a.replace("{tmp}", str(tmp_path)) for a in args] + ["--out", str(tmp_path / "x.yaml")])
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("remp-robot: error:"), res.stderr
    assert not (tmp_path / "x.yaml").exists()


def test_a_folder_without_the_board_fails_with_exit_1(sim_run, tmp_path):
    """Work done, no calibration: every frame blanked -> exit 1, JSON with the error."""
    import shutil

    import cv2

    _, _, data_dir = sim_run
    broken = tmp_path / "blank"
    shutil.copytree(data_dir, broken)
    for png in broken.glob("view-*/color.png"):
        cv2.imwrite(str(png), np.full((720, 1280, 3), 128, np.uint8))
    res = _invoke(["calibrate", "hand-eye", "--from-dir", str(broken), "--out", str(tmp_path / "h.yaml"), "--json"])
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert out["residual"] is None and "0 views show the board" in out["error"]
    assert not (tmp_path / "h.yaml").exists()


def test_hand_eye_on_the_lab_backend_refuses_cleanly_without_a_robot():
    res = _invoke(["calibrate", "hand-eye", "--backend", "ur", "--robot-ip", "127.0.0.1", "--yes",
                   "--set", "ur.timeout_s=1.0"])
    assert res.exit_code == 2, res.output
    assert "127.0.0.1" in res.output and "Traceback" not in res.output
    res = _invoke(["calibrate", "hand-eye", "--backend", "ur", "--board-at", "oops"])
    assert res.exit_code == 2 and "--board-at" in res.output
