"""Perception building blocks on synthetic data (no sim, no open3d)."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.config import Config, PerceptionConfig
from remp_robot.errors import InputError
from remp_robot.perception import (AmbiguousMatchError, ExtraObjectError, MissingObjectError, associate,
                                   make_segmenter, register_mask, register_segmenter, rotational_symmetry,
                                   segmenter_names)
from remp_robot.perception.association import hungarian
from remp_robot.perception.ortho import OrthoGrid, make_ortho
from remp_robot.perception.polygons import make_object, objects_from_labels, signed_area
from remp_robot.model.pose import wrap_angle as wrap
from remp_robot.perception.seg_depth import depth_labels
from remp_robot.perception.segment import Segmentation

RES = 0.002
GRID = OrthoGrid.over(0.30, 0.20, RES)


def rect(w, h):
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


L_SHAPE = np.array([[0, 0], [0.08, 0], [0.08, 0.03], [0.03, 0.03], [0.03, 0.06], [0, 0.06]]) + [0.01, -0.02]


def place(poly, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return poly @ np.array([[c, s], [-s, c]]) + pose[:2]


def cloud_of(polys, heights, colors, step=0.001):
    """A dense synthetic top-down cloud: table at z = 0 (grey) and prisms."""
    import shapely

    xs, ys = np.meshgrid(np.arange(0, 0.30, step) + step / 2, np.arange(0, 0.20, step) + step / 2)
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    rgb = np.full((len(pts), 3), 140, np.uint8)
    P = shapely.points(pts[:, :2])
    for poly, h, col in zip(polys, heights, colors):
        inside = shapely.contains(shapely.Polygon(poly), P)
        pts[inside, 2] = h
        rgb[inside] = col
    return pts, rgb


def view_of(polys, heights=None, colors=None):
    heights = heights or [0.05] * len(polys)
    colors = colors or [(200, 30, 40), (40, 180, 60), (50, 80, 220), (240, 220, 30)][: len(polys)]
    pts, rgb = cloud_of(polys, heights, colors)
    return make_ortho(pts, rgb, GRID)


def objects_of(view, cfg=PerceptionConfig()):
    seg = depth_labels(view, cfg)
    return objects_from_labels(view, seg.labels, seg.n, cfg.polygon_tolerance_m)


# ----------------------------------------------------------------- ortho grid
def test_grid_mapping_round_trip_and_cells():
    g = OrthoGrid.over(0.78, 0.52, 0.002)
    assert g.shape == (260, 390)
    xy = np.array([[0.001, 0.001], [0.779, 0.519], [0.3, 0.2]])
    assert np.allclose(g.to_workspace(g.to_image(xy)), xy)
    row, col, inside = g.cell_of(np.array([[0.0011, 0.0031], [0.78, 0.1], [-0.001, 0.1]]))
    assert (row[0], col[0]) == (1, 0) and inside.tolist() == [True, False, False]
    assert np.allclose(g.to_workspace(np.array([0, 0])), [0.001, 0.001])  # pixel centre


def test_ortho_keeps_highest_point_and_its_colour():
    g = OrthoGrid(0.01, 1, 2)
    pts = np.array([[0.005, 0.005, 0.0], [0.005, 0.005, 0.05], [0.015, 0.005, 0.0]])
    rgb = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0]], np.uint8)
    v = make_ortho(pts, rgb, g)
    assert v.height[0, 0] == pytest.approx(0.05) and v.color[0, 0].tolist() == [255, 0, 0]
    assert v.count.tolist() == [[2, 1]] and v.valid.all()


# ----------------------------------------------------------------- segmenter
def test_touching_objects_of_equal_height_split_by_colour():
    a = place(rect(0.06, 0.04), [0.10, 0.10, 0.0])
    b = place(rect(0.06, 0.04), [0.16, 0.10, 0.0])  # shares the edge x = 0.13
    objs = objects_of(view_of([a, b]))
    assert len(objs) == 2
    xs = sorted(o.pose[0] for o in objs)
    assert xs == pytest.approx([0.10, 0.16], abs=0.0015)
    assert all(o.area_m2 == pytest.approx(0.0024, rel=0.08) for o in objs)


def test_same_colour_touching_objects_split_by_height():
    a = place(rect(0.06, 0.04), [0.10, 0.10, 0.0])
    b = place(rect(0.06, 0.04), [0.16, 0.10, 0.0])
    objs = objects_of(view_of([a, b], heights=[0.05, 0.03], colors=[(200, 30, 40)] * 2))
    assert sorted(round(o.height_m, 3) for o in objs) == [0.03, 0.05]


def test_object_outline_pose_height_colour():
    poly = place(L_SHAPE, [0.15, 0.10, 0.6])
    (o,) = objects_of(view_of([poly], colors=[(10, 200, 250)]))
    assert signed_area(o.polygon) > 0
    assert o.height_m == pytest.approx(0.05, abs=1e-6)
    assert o.color == "#0ac8fa"
    assert o.bbox_px[2] > o.bbox_px[0] and o.mask.shape == (o.bbox_px[3] - o.bbox_px[1], o.bbox_px[2] - o.bbox_px[0])
    assert -np.pi / 2 <= o.pose[2] < np.pi / 2
    assert abs(signed_area(o.polygon) - signed_area(poly)) < 0.06 * signed_area(poly)


def test_segmenter_registry():
    assert {"depth", "sam"} <= set(segmenter_names())
    with pytest.raises(InputError, match="unknown segmenter"):
        make_segmenter("nope", PerceptionConfig())

    class Nothing:
        name = "nothing"

        def segment(self, view):
            return Segmentation(np.zeros(view.grid.shape, np.int32), 0, "nothing")

    register_segmenter("nothing")(lambda cfg: Nothing())
    assert make_segmenter("nothing", PerceptionConfig()).segment(view_of([])).n == 0


# ----------------------------------------------------------------- registration
def test_rotational_symmetry_orders():
    assert rotational_symmetry(rect(0.1, 0.1)) == 4
    assert rotational_symmetry(rect(0.1, 0.05)) == 2
    assert rotational_symmetry(L_SHAPE) == 1
    tri = np.array([[np.cos(a), np.sin(a)] for a in np.arange(3) * 2 * np.pi / 3]) * 0.05 + [0.02, 0.01]
    assert rotational_symmetry(tri) == 3


@pytest.mark.parametrize("theta", [0.3, -2.5, 3.0])
def test_registration_of_asymmetric_shape(theta):
    pose = np.array([0.14, 0.09, theta])
    (o,) = objects_of(view_of([place(L_SHAPE, pose)]))
    r = register_mask(L_SHAPE, o.mask, GRID, (o.bbox_px[0], o.bbox_px[1]))
    assert r.symmetry == 1
    assert np.linalg.norm(r.pose[:2] - pose[:2]) < 0.001
    assert abs(wrap(r.pose[2] - theta)) < np.radians(1.0)
    assert r.iou > 0.9 and r.error_m < 0.001


def test_symmetric_shape_gets_stable_theta_near_prior():
    poly = rect(0.08, 0.04) + [0.01, 0.005]  # not centred on its own origin
    pose = np.array([0.15, 0.10, 0.2])
    (o,) = objects_of(view_of([place(poly, pose)]))
    off = (o.bbox_px[0], o.bbox_px[1])
    free = register_mask(poly, o.mask, GRID, off)
    assert free.symmetry == 2 and abs(free.pose[2] - 0.2) < np.radians(1.0)  # the equivalent nearest 0
    near = register_mask(poly, o.mask, GRID, off, prior=np.array([0, 0, 0.2 + np.pi - 0.1]))
    assert abs(wrap(near.pose[2] - (0.2 + np.pi))) < np.radians(1.0)
    # both place the same footprint
    assert np.allclose(place(poly, free.pose), place(poly, near.pose)[[2, 3, 0, 1]], atol=0.001)


# ----------------------------------------------------------------- association
def test_hungarian_is_optimal():
    import itertools

    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(1, 5))
        m = int(rng.integers(n, 6))
        C = rng.random((n, m))
        a = hungarian(C)
        best = min(sum(C[i, p[i]] for i in range(n)) for p in itertools.permutations(range(m), n))
        assert sum(C[i, a[i]] for i in range(n)) == pytest.approx(best)


SHAPES = [L_SHAPE, rect(0.05, 0.03), rect(0.04, 0.04)]
START = [[0.06, 0.05, 0.0], [0.20, 0.05, 0.3], [0.22, 0.15, 0.0]]
GOAL = [[0.20, 0.06, 2.0], [0.07, 0.15, -1.0], [0.08, 0.06, 0.7]]


def _views():
    s = view_of([place(p, q) for p, q in zip(SHAPES, START)])
    g = view_of([place(p, q) for p, q in zip(SHAPES, GOAL)])
    return s, objects_of(s), g, objects_of(g)


def test_association_by_shape_and_colour_survives_shuffle_and_rotation():
    _, s_objs, g_view, g_objs = _views()
    rng = np.random.default_rng(1)
    perm = rng.permutation(len(g_objs))
    goal = [g_objs[k] for k in perm]
    assoc = associate(s_objs, goal, g_view.grid, PerceptionConfig())
    for m in assoc.matches:
        a, b = s_objs[m.start], goal[m.goal]
        assert a.color == b.color
        assert m.registration.iou > 0.85


def test_association_refuses_missing_extra_and_ambiguous():
    _, s_objs, g_view, g_objs = _views()
    cfg = PerceptionConfig()
    with pytest.raises(MissingObjectError, match="start object"):
        associate(s_objs, g_objs[:2], g_view.grid, cfg)
    with pytest.raises(ExtraObjectError, match="goal object"):
        associate(s_objs[:2], g_objs, g_view.grid, cfg)
    # two identical red boxes: either pairing fits
    twins = view_of([place(rect(0.05, 0.03), [0.07, 0.06, 0]), place(rect(0.05, 0.03), [0.2, 0.12, 1.0])],
                    colors=[(200, 30, 40)] * 2)
    twins2 = view_of([place(rect(0.05, 0.03), [0.07, 0.14, 0.5]), place(rect(0.05, 0.03), [0.22, 0.05, 0])],
                     colors=[(200, 30, 40)] * 2)
    with pytest.raises(AmbiguousMatchError):
        associate(objects_of(twins), objects_of(twins2), twins2.grid, cfg)


def test_make_object_of_empty_mask_is_none():
    v = view_of([])
    assert make_object(v, np.zeros(v.grid.shape, bool), 1, 0.002) is None


# ----------------------------------------------------------------- config
def test_perception_config_section():
    cfg = Config()
    assert cfg.perception.segmenter == "depth" and cfg.perception.sam_model == "vit_b"
    from remp_robot.config import load_config

    assert load_config(None, ["perception.resolution_m=0.003"]).perception.resolution_m == 0.003
    with pytest.raises(InputError):
        load_config(None, ["perception.resolution_m=-1"])
