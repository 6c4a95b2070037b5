"""Time-parametrised Cartesian and joint paths with trapezoidal speed profiles.

What the UR controller does for ``moveL`` / ``moveJ``, reproduced for the sim: a path
through waypoints, one rest-to-rest trapezoidal profile per segment (``blend`` off) or
over the whole path (blended, the corners passed at speed).  Pure numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from remp_robot.model.transform import matrix_to_rotvec, rotvec_to_matrix


@dataclass(frozen=True)
class Trapezoid:
    """Rest-to-rest profile over ``length`` with limits ``v`` and ``a``."""

    length: float
    v: float
    a: float

    @property
    def _ramp(self) -> tuple[float, float]:
        """(peak speed, ramp time)."""
        v_peak = min(self.v, math.sqrt(max(self.length, 0.0) * self.a))
        return v_peak, v_peak / self.a

    @property
    def duration(self) -> float:
        if self.length <= 0:
            return 0.0
        v_peak, t_ramp = self._ramp
        return 2 * t_ramp + (self.length - v_peak * t_ramp) / v_peak

    def s(self, t: float) -> float:
        """Distance covered at time ``t``."""
        if self.length <= 0:
            return 0.0
        v_peak, t_ramp = self._ramp
        T = self.duration
        t = min(max(t, 0.0), T)
        if t < t_ramp:
            return 0.5 * self.a * t * t
        if t > T - t_ramp:
            r = T - t
            return self.length - 0.5 * self.a * r * r
        return 0.5 * self.a * t_ramp * t_ramp + v_peak * (t - t_ramp)


class CartesianPath:
    """Straight segments between TCP poses ``(p (3,), R (3,3))``, rotation by the
    shortest rotation of each segment, in step with translation.

    A segment's length in the profile is ``max(translation, rotation * v / omega)``, so
    neither the tool speed ``v`` nor the rotation rate ``omega`` is exceeded.
    """

    def __init__(self, positions: np.ndarray, rotations: list[np.ndarray], v: float, a: float,
                 omega: float, blend: bool):
        self.p = np.asarray(positions, dtype=float)
        self.R = [np.asarray(R, dtype=float) for R in rotations]
        self.rv = [matrix_to_rotvec(Ra.T @ Rb) for Ra, Rb in zip(self.R[:-1], self.R[1:])]
        trans = np.linalg.norm(np.diff(self.p, axis=0), axis=1)
        rot = np.array([np.linalg.norm(r) for r in self.rv])
        self.seg = np.maximum(trans, rot * v / omega) if len(trans) else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg)])
        if blend:
            self.profiles = [Trapezoid(float(self.cum[-1]), v, a)]
        else:
            self.profiles = [Trapezoid(float(L), v, a) for L in self.seg]
        self.blend = blend
        self.starts = np.concatenate([[0.0], np.cumsum([pr.duration for pr in self.profiles])])

    @property
    def duration(self) -> float:
        return float(self.starts[-1])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and rotation at time ``t`` (clamped to the path)."""
        if len(self.seg) == 0:
            return self.p[0], self.R[0]
        k = int(np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.profiles) - 1))
        s_local = self.profiles[k].s(t - self.starts[k])
        s = s_local if self.blend else self.cum[k] + s_local
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg) - 1))
        f = 0.0 if self.seg[i] <= 0 else min(1.0, max(0.0, (s - self.cum[i]) / self.seg[i]))
        pos = self.p[i] + f * (self.p[i + 1] - self.p[i])
        R = self.R[i] @ rotvec_to_matrix(f * self.rv[i])
        return pos, R


def joint_profile(q0: np.ndarray, q1: np.ndarray, v: float, a: float) -> tuple[Trapezoid, np.ndarray]:
    """``moveJ``: every joint in step, the largest move setting the profile."""
    dq = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
    return Trapezoid(float(np.abs(dq).max()), v, a), dq
