"""``sim --live``: the simulator's true state in the viewer (no camera, no session file).

The same channels as a session, as far as ``sim`` has them: ``/scene`` (the objects where
the simulator has them, labelled ``actual``; their goals; the plan's paths),
``/tf`` with the arm's frames (:class:`~remp_robot.session.arm.ArmSampler`), the URDF,
``/remp/plan``, ``/remp/command``, ``/remp/vacuum`` and a ``/log`` line per action.
"""
from __future__ import annotations

import math
import time

import numpy as np

from remp_robot.config import Config
from remp_robot.session import view3d
from remp_robot.session.arm import ArmSampler, cell_urdf
from remp_robot.session.feed import SessionFeed


class TruthView:
    def __init__(self, feed: SessionFeed, scene, cfg: Config, plan=None):
        self.feed, self.scene, self.cfg = feed, scene, cfg
        self.plan = list(plan.actions) if plan is not None else []
        self.done = 0
        feed.log("/robot_description", {"name": "ur5e_vgc10", "data": cell_urdf(cfg)})
        self._scene(np.asarray(scene.start_state, float))

    def watch(self, cell) -> ArmSampler:
        """For :func:`~remp_robot.loop.truth.plan_and_execute`'s ``watch``: the arm's frames."""
        return ArmSampler(self.feed, cell.robot, self.cfg)

    def _scene(self, state, t: int | None = None) -> None:
        t = time.time_ns() if t is None else t
        ws, c = self.scene.workspace, self.cfg.cell
        fixed = view3d.table_entities(ws.width, ws.depth, c.fence_margin_m, c.fence_max_z_m, t)
        self.feed.log("/scene", view3d.scene_update(self.scene, state, t, actions=self.plan[self.done:],
                                                    first_index=self.done, fixed=fixed), t)

    def on_phase(self, name: str, step) -> None:
        """The loop's ``on_phase`` (``sim --planner``): each plan when it is made."""
        if name == "plan" and step.plan is not None:
            from remp_robot.model.io import plan_to_dict

            self.plan, self.done = list(step.plan.actions), 0
            self.feed.log("/remp/plan", {"step": int(step.index), "seed": step.seed, "planner": step.plan.planner,
                                         "plan": plan_to_dict(step.plan)})
            self._scene(np.asarray(step.state, float))

    def on_action(self, done) -> None:
        """``sim``'s progress callback: an action done, its commands, the true state after it."""
        r = done.report
        times = list(r.command_times_ns)
        for seq, (cmd, res) in enumerate(r.commands):
            t = times[seq] if seq < len(times) else time.time_ns()
            self.feed.log("/remp/command", {"step": r.index, "action_index": r.index, "seq": seq, "command": cmd,
                                            "result": res}, t)
            if cmd.get("kind") == "vacuum":
                on = bool(cmd.get("on"))
                self.feed.log("/remp/vacuum", {"step": r.index, "on": on, "status": str(res.get("status")),
                                               "holding": on and res.get("status") == "ok",
                                               "channels": list(cmd.get("channels") or []),
                                               "pct": cmd.get("vacuum_pct")}, t)
        self.done += 1
        if done.state is not None:
            self._scene(np.asarray(done.state, float))
        e = done.final_error
        self.feed.log("/log", view3d.log_line(
            f"action {r.index}: {r.object_id} {r.primitive} {r.status.value}, robot time {r.robot_time_s:.2f} s "
            f"(simulated), actual error {e.position_m * 1e3:.2f} mm {math.degrees(e.angle_rad):.2f} deg",
            time.time_ns()))


class _LockedArm:
    """``state().q`` of an emulated cell's arm, read under the emulator's lock."""

    def __init__(self, cell):
        self.cell = cell

    def state(self):
        from types import SimpleNamespace

        with self.cell.lock:
            return SimpleNamespace(q=self.cell.world.arm_q())


class EmulatorView:
    """``emulate serve --live``: the emulated world's truth (objects, vacuum, the arm's frames)."""

    def __init__(self, feed: SessionFeed, cell, cfg: Config):
        self.feed, self.cell, self.cfg = feed, cell, cfg
        self.truth = TruthView(feed, cell.scene, cfg)
        self.arm = ArmSampler(feed, _LockedArm(cell), cfg)

    def __enter__(self) -> "EmulatorView":
        self.arm.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.arm.stop()

    def tick(self) -> None:
        """The objects where the emulator has them and its vacuum (call a few times a second)."""
        st = self.cell.state()
        state = np.array([o["pose"] for o in st["objects"].values()], float)
        self.truth._scene(state)
        vac = st.get("vacuum_pct") or {}
        self.feed.log("/remp/vacuum", {"step": -1, "on": bool(st.get("held") is not None),
                                       "status": "held" if st.get("held") else "free",
                                       "holding": st.get("held") is not None, "channels": sorted(vac),
                                       "pct": max(vac.values()) if vac else None})
