"""The camera observer's later looks: a known object that is not found stops the loop
with its name (the run's result says so), it is not a bad-input error."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.loop import observe as observe_mod
from remp_robot.loop.engine import Stop


def test_a_known_object_lost_on_a_later_look_stops_the_loop(monkeypatch):
    def lose(*a, **k):
        raise InputError("o1 not found near x=0.300 y=0.200")

    monkeypatch.setattr(observe_mod, "observe_known", lose)
    obs = observe_mod.CameraObserver.__new__(observe_mod.CameraObserver)
    obs.known, obs.cfg = [], Config()
    with pytest.raises(Stop, match=r"lost track of the objects: o1 not found") as e:
        obs.track(SimpleNamespace(view=None), np.zeros((1, 3)))
    assert isinstance(e.value, observe_mod.LoopError)  # replay still records it as a state difference
