"""Straight SE(2) moves keep their turning direction through a plan file's rounding."""
import math

import numpy as np
import pytest

from remp_robot.model.pose import interpolate_path, interpolate_segment, split_half_turns, straight_path


def _written(path: np.ndarray) -> np.ndarray:
    return np.array([[round(float(v), 6) for v in p] for p in path])  # as plan_to_dict writes it


@pytest.mark.parametrize("turn", [-math.pi, math.pi, -math.pi + 2e-4, math.pi - 1e-7])
def test_a_half_turn_is_read_back_turning_the_way_it_was_checked(turn):
    a = np.array([0.30, 0.20, 0.0])
    b = np.array([0.36, 0.25, turn])
    checked = interpolate_segment(a, b, 0.002, math.radians(0.5), include_start=True)
    path = straight_path(a, b)
    assert len(path) == 3
    read = interpolate_path(_written(path), 0.002, math.radians(0.5))
    # the same sweep: every pose read back lies on the checked segment's arc
    assert np.sign(read[-1, 2] - read[0, 2]) == np.sign(checked[-1, 2] - checked[0, 2])
    assert abs((read[-1, 2] - read[0, 2]) - (checked[-1, 2] - checked[0, 2])) < 1e-5
    if turn == -math.pi:  # without the midpoint, the rounded file would turn the other way
        plain = interpolate_path(_written(np.array([a, b])), 0.002, math.radians(0.5))
        assert np.sign(plain[-1, 2] - plain[0, 2]) != np.sign(checked[-1, 2] - checked[0, 2])


def test_an_ordinary_straight_move_is_two_poses():
    path = straight_path([0.1, 0.1, 0.0], [0.2, 0.1, 2.0])
    np.testing.assert_allclose(path, [[0.1, 0.1, 0.0], [0.2, 0.1, 2.0]])


def test_only_the_half_turn_segments_of_a_path_are_split():
    path = split_half_turns(np.array([[0.1, 0.1, 0.0], [0.2, 0.1, 1.0], [0.3, 0.1, 1.0 - math.pi]]))
    np.testing.assert_allclose(path, [[0.1, 0.1, 0.0], [0.2, 0.1, 1.0], [0.25, 0.1, 1.0 - math.pi / 2],
                                      [0.3, 0.1, 1.0 - math.pi]])
