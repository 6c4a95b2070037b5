"""remp-frame/1 folders: round trip and clear errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from remp_robot.model.frame import Frame, FrameFormatError, Intrinsics, read_frame, write_frame
from remp_robot.backends.sim.trajectory import CartesianPath, Trapezoid
from remp_robot.planning.costs import trapezoid_time
from remp_robot.model.transform import matrix_to_rotvec, pose6_to_T, rot_z, rotvec_to_matrix, T_to_pose6


def _frame():
    rng = np.random.default_rng(0)
    color = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    depth = rng.integers(0, 9000, (24, 32), dtype=np.uint16)
    T = np.eye(4)
    T[:3, 3] = [0.39, 0.26, 0.6]
    return Frame(color, depth, 0.0001, Intrinsics(32, 24, 30.0, 30.0, 16.0, 12.0), 12.5, "test", T,
                 {"serial": "x1"})


def test_frame_round_trip(tmp_path):
    f = _frame()
    write_frame(f, tmp_path / "f")
    g = read_frame(tmp_path / "f")
    assert np.array_equal(g.color, f.color) and np.array_equal(g.depth_raw, f.depth_raw)
    assert g.intrinsics == f.intrinsics and g.extra["serial"] == "x1"
    assert np.allclose(g.T_camera_in_workspace, f.T_camera_in_workspace)
    assert np.isnan(g.depth_m[f.depth_raw == 0]).all()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("intrinsics"), "intrinsics"),
    (lambda d: d.update(format="x"), "format"),
    (lambda d: d.update(depth_scale_m=-1), "depth_scale_m"),
    (lambda d: d.update(T_camera_in_workspace=[[1, 0], [0, 1]]), "T_camera_in_workspace"),
    (lambda d: d.update(T_camera_in_workspace=np.diag([2.0, 2.0, 2.0, 1.0]).tolist()), "rotation"),
    (lambda d: d.update(width=99), "images are not"),
])
def test_broken_frames_are_clear_errors(tmp_path, edit, message):
    folder = write_frame(_frame(), tmp_path / "f")
    doc = json.loads((folder / "frame.json").read_text())
    edit(doc)
    (folder / "frame.json").write_text(json.dumps(doc))
    with pytest.raises(FrameFormatError, match=message):
        read_frame(folder)


def test_missing_frame_files(tmp_path):
    with pytest.raises(FrameFormatError, match="no frame.json"):
        read_frame(tmp_path)
    folder = write_frame(_frame(), tmp_path / "f")
    (folder / "depth.png").unlink()
    with pytest.raises(FrameFormatError, match="depth.png"):
        read_frame(folder)


def test_trapezoid_matches_the_time_model_and_ends_exactly():
    for d in (0.001, 0.05, 0.4):
        tr = Trapezoid(d, 0.25, 1.2)
        assert tr.duration == pytest.approx(trapezoid_time(d, 0.25, 1.2))
        assert tr.s(tr.duration) == pytest.approx(d) and tr.s(0) == 0
        ts = np.linspace(0, tr.duration, 50)
        assert np.all(np.diff([tr.s(t) for t in ts]) >= -1e-15)


def test_cartesian_path_passes_its_waypoints_and_turns_in_step():
    ps = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]], float)
    Rs = [rot_z(0.0), rot_z(0.5), rot_z(1.0)]
    path = CartesianPath(ps, Rs, v=0.1, a=1.0, omega=1.0, blend=False)
    pos, R = path.at(path.duration)
    assert np.allclose(pos, ps[-1]) and np.allclose(R, Rs[-1])
    pos, R = path.at(path.starts[1])  # stops at the corner when not blended
    assert np.allclose(pos, ps[1]) and np.allclose(R, Rs[1], atol=1e-9)
    blended = CartesianPath(ps, Rs, v=0.1, a=1.0, omega=1.0, blend=True)
    assert blended.duration < path.duration


def test_rotvec_round_trips_including_near_pi():
    rng = np.random.default_rng(1)
    for rv in [*rng.normal(size=(20, 3)), np.array([np.pi, 0, 0]), np.array([0, 0, np.pi - 1e-7])]:
        R = rotvec_to_matrix(rv)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-6)
    pose = np.array([0.1, -0.2, 0.3, 0.2, -1.0, 2.0])
    assert np.allclose(T_to_pose6(pose6_to_T(pose)), pose)
