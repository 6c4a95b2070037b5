"""The live status line of ``plan`` on a terminal: elapsed time, the best plan so far, the bound.

Shown only when stderr is a terminal and the command is not asked for ``--json``; the
planners tell it each whole plan they find through ``PlanOptions.on_plan``.  A daemon
thread redraws the line a few times a second and is joined (bounded) on exit.
"""
from __future__ import annotations

import sys
import threading
import time
from contextlib import AbstractContextManager

REDRAW_S = 0.25


class PlanStatus(AbstractContextManager):
    """``with PlanStatus(name, planner, bound, enabled) as status: plan(..., on_plan=status.found)``."""

    def __init__(self, scene: str, planner: str, bound: int, enabled: bool):
        self.scene, self.planner, self.bound, self.enabled = scene, planner, bound, enabled
        self.best: int | None = None
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._status = None

    def found(self, n_actions: int) -> None:
        if self.best is None or n_actions < self.best:
            self.best = n_actions

    def text(self) -> str:
        best = "no plan yet" if self.best is None else f"best {self.best} actions"
        return (f"planning {self.scene} with {self.planner}: {time.monotonic() - self._t0:.1f} s, {best}, "
                f"lower bound {self.bound}")

    def __enter__(self) -> "PlanStatus":
        if self.enabled:
            from rich.console import Console

            self._status = Console(stderr=True).status(self.text())
            self._status.start()
            self._thread = threading.Thread(target=self._redraw, name="plan-status", daemon=True)
            self._thread.start()
        return self

    def _redraw(self) -> None:
        while not self._stop.wait(REDRAW_S):
            self._status.update(self.text())

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2 * REDRAW_S + 1.0)
        if self._status is not None:
            self._status.stop()


def wanted(as_json: bool) -> bool:
    """A status line only for a person at a terminal."""
    return not as_json and sys.stderr.isatty()
