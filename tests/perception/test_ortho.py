"""The top-down grid and view."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.perception.ortho import OrthoGrid, make_ortho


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
