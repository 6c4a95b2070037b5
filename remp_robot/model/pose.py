"""SE(2) poses as ``(x, y, theta)`` numpy rows (metres, radians)."""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """Wrap an angle (or an array of angles) into [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def angle_diff(a, b):
    """Signed shortest difference ``b - a`` along the circle, in [-pi, pi)."""
    return wrap_angle(np.asarray(b) - np.asarray(a))


def pose_distance(a, b) -> tuple[float, float]:
    """Translation distance (m) and absolute shortest rotation (rad) between two poses."""
    d = math.hypot(float(b[0]) - float(a[0]), float(b[1]) - float(a[1]))
    return d, abs(float(angle_diff(a[2], b[2])))


def interpolate_segment(a, b, step_m: float, step_rad: float, include_start: bool = False) -> np.ndarray:
    """Poses along a straight SE(2) segment, x/y linear and theta along the shorter arc.

    The step count is chosen so that consecutive poses differ by at most ``step_m`` in
    translation and ``step_rad`` in rotation (the rule of ``remp-plan/1`` push paths).
    Returns an ``(n, 3)`` array that ends exactly at ``b`` (theta unwrapped relative to
    ``a``) and starts at ``a`` only when ``include_start``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    dx, dy = b[0] - a[0], b[1] - a[1]
    dth = float(angle_diff(a[2], b[2]))
    n = max(1, int(math.ceil(max(math.hypot(dx, dy) / step_m, abs(dth) / step_rad))))
    t = np.arange(0 if include_start else 1, n + 1, dtype=float) / n
    return np.column_stack([a[0] + t * dx, a[1] + t * dy, a[2] + t * dth])


HALF_TURN_SLACK_RAD = 1e-3


def straight_path(a, b) -> np.ndarray:
    """The path of the straight SE(2) move from ``a`` to ``b``: ``[a, b]`` through
    :func:`split_half_turns`."""
    return split_half_turns(np.array([np.asarray(a, dtype=float), np.asarray(b, dtype=float)]))


def split_half_turns(path: np.ndarray) -> np.ndarray:
    """``path`` with the midpoint (as :func:`interpolate_segment` goes) added to every
    segment that turns within ``HALF_TURN_SLACK_RAD`` of a half turn.  Such a segment's
    shorter arc is a tie that rounding (a plan file keeps 6 decimals) can send the other
    way round, past poses nobody checked; each half has one clear direction."""
    path = np.asarray(path, dtype=float)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        dth = float(angle_diff(a[2], b[2]))
        if abs(dth) >= math.pi - HALF_TURN_SLACK_RAD:
            out.append(np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, a[2] + dth / 2]))
        out.append(b)
    return np.array(out)


def interpolate_path(path: np.ndarray, step_m: float, step_rad: float) -> np.ndarray:
    """All checked poses of a multi-segment path, including its first pose."""
    path = np.asarray(path, dtype=float)
    segments = (interpolate_segment(a, b, step_m, step_rad) for a, b in zip(path[:-1], path[1:]))
    return np.concatenate([path[:1], *segments])


def path_length_xy(path: np.ndarray) -> float:
    """Translation length of a polyline of poses (m)."""
    path = np.asarray(path, dtype=float)
    return float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())  # 0 for fewer than two poses


def path_rotation(path: np.ndarray) -> float:
    """Total absolute rotation along a polyline of poses, shorter arc per segment (rad)."""
    path = np.asarray(path, dtype=float)
    return float(np.abs(angle_diff(path[:-1, 2], path[1:, 2])).sum())  # 0 for fewer than two poses
