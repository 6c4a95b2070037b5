"""``report``: a self-contained HTML page of a session, with its PNGs beside it.

``<out>/index.html`` + ``<out>/goal.png``, ``timeline.png``, ``step-NN.png``: per step the
orthographic view with the segments and outlines drawn on it, and the table with the
observed footprints, the goal footprints (dashed) and the planned action(s) (pick-n-place
arrows, push paths); a timeline of looking, perception, planning and motion; the
commands of each action in a fold-out table.  The page only links PNGs in its own
folder, so the folder can be copied or zipped as it is.
"""
from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from remp_robot.model.files import atomic_write, ensure_dir
from remp_robot.session import draw
from remp_robot.session.reader import RecordedStep, Session

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:1.5em auto;max-width:1150px;color:#222}
h1{font-size:1.4em;margin-bottom:.2em} h2{font-size:1.1em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0} td,th{border:1px solid #ddd;padding:2px 6px;text-align:left}
th{background:#f4f4f4} .ok{color:#2a7d2a;font-weight:600} .bad{color:#b22;font-weight:600} .muted{color:#777}
img{max-width:100%} .kv td:first-child{color:#555} details{margin:.3em 0} code{font-size:.85em}
.step{margin-bottom:1.2em}
"""


def _fmt_s(v) -> str:
    return "" if v is None else f"{float(v):.2f} s"


def _step_times(st: RecordedStep) -> dict:
    t = st.step_msg.timings_s
    return {"step": st.index, "look_s": t.get("look_s"), "perceive_s": t.get("total"), "plan_s": t.get("plan_s"),
            "act_s": t.get("act_s"), "robot_time_s": st.action.robot_time_s if st.action else None}


def _step_figure(session: Session, scene, st: RecordedStep, out: Path) -> Path:
    import matplotlib.pyplot as plt

    ws = session.workspace
    w, d = ws.width, ws.depth
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 11.0 / 2 * d / w + 0.9))
    per = st.perception
    objs = per.objects if per else []
    res = float(((per.grid if per else None) or {}).get("resolution_m") or session.config.perception.resolution_m)
    draw.setup_table(a1, w, d, f"step {st.index}: top-down view, segments (tinted) and outlines "
                               f"({len(objs)} objects, {(per.segmenter if per else None) or '?'})")
    ortho = st.ortho_color
    if ortho is not None:
        draw.draw_view(a1, ortho, res)
    labels = st.labels
    if labels is not None:
        draw.draw_labels(a1, labels, res)
    draw.draw_perceived(a1, objs, draw.perceived_names(objs, scene, st.state))
    title = f"step {st.index}: observed vs goal" + (", and the plan" if st.plan_msg else ", and the action")
    draw.setup_table(a2, w, d, title)
    if ortho is not None:
        draw.draw_view(a2, ortho, res, alpha=0.35)
    if scene is not None and len(st.state) == scene.n:
        draw.draw_scene_state(a2, scene, st.state, at_goal=st.step_msg.at_goal)
        if st.plan is not None:
            draw.draw_plan(a2, scene, st.plan)
        elif st.action is not None and st.action.path:
            draw.draw_action(a2, scene, st.action.object, st.action.primitive, np.asarray(st.action.path), number=1)
        draw.legend(a2)
    fig.tight_layout()
    return draw.save(fig, out)


def _goal_figure(session: Session, scene, out: Path) -> Path | None:
    import matplotlib.pyplot as plt

    view = session.goal_view()
    if view is None:
        return None
    ws = session.workspace
    fig, ax = plt.subplots(figsize=(5.5, 5.5 * ws.depth / ws.width + 0.6))
    draw.setup_table(ax, ws.width, ws.depth, "goal photo, with the goal footprints the loop read from it")
    draw.draw_view(ax, view.color, view.grid.resolution_m)
    if scene is not None:
        for i, o in enumerate(scene.objects):
            draw.draw_polygon(ax, draw.place_vertices(o.polygon, o.goal), color="white", lw=2.0, ls="--")
            draw.draw_polygon(ax, draw.place_vertices(o.polygon, o.goal), color=draw.object_color(scene, i), lw=1.2,
                              ls="--", label=o.id)
    return draw.save(fig, out)


def _errors_table(st: RecordedStep, tol_m: float, tol_rad: float) -> str:
    rows = []
    for i, oid in enumerate(st.object_ids):
        e = st.step_msg.errors.get(oid)
        pm, ar = (e.position_m, e.angle_rad) if e else (None, None)
        ok = pm is not None and ar is not None and pm <= tol_m and ar <= tol_rad
        pose = st.state[i] if i < len(st.state) else None
        pose_s = "" if pose is None else f"{pose[0]:.3f}, {pose[1]:.3f}, {math.degrees(pose[2]):.1f}°"
        rows.append(f"<tr><td>{html.escape(oid)}</td><td>{pose_s}</td>"
                    f"<td>{'' if pm is None else f'{pm * 1e3:.1f} mm'}</td>"
                    f"<td>{'' if ar is None else f'{math.degrees(ar):.1f}°'}</td>"
                    f"<td class='{'ok' if ok else 'bad'}'>{'at goal' if ok else 'not yet'}</td></tr>")
    return ("<table><tr><th>object</th><th>observed x, y, θ</th><th>position error</th><th>angle error</th>"
            "<th></th></tr>" + "".join(rows) + "</table>")


def _commands_table(st: RecordedStep) -> str:
    if not st.commands:
        return ""
    rows = []
    for c in st.commands:
        cmd, res = c.command, c.result
        kind = cmd.get("kind", "?")
        if kind == "vacuum":
            what = f"vacuum {'on' if cmd.get('on') else 'off'} {','.join(cmd.get('channels') or [])} " \
                   f"{cmd.get('vacuum_pct', '')} %"
        elif kind == "move_linear":
            poses = cmd.get("poses") or []
            last = poses[-1] if poses else []
            what = (f"moveL {len(poses)} pose(s) to [{', '.join(f'{v:.3f}' for v in last[:3])}] "
                    f"at {cmd.get('speed_m_s')} m/s")
        elif kind == "move_joints":
            what = f"moveJ to [{', '.join(f'{v:.2f}' for v in cmd.get('q') or [])}]"
        else:
            what = html.escape(json.dumps(cmd)[:120])
        st_cls = "ok" if res.get("status") == "ok" else "bad"
        det = res.get("details") or {}
        det_s = html.escape(", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in det.items()))
        rows.append(f"<tr><td>{c.seq}</td><td>{html.escape(what)}</td><td class='{st_cls}'>"
                    f"{html.escape(str(res.get('status')))}</td><td>{_fmt_s(res.get('duration_s'))}</td>"
                    f"<td>{html.escape(str(res.get('message') or ''))} <span class='muted'>{det_s}</span></td></tr>")
    return (f"<details><summary>{len(st.commands)} commands</summary><table><tr><th>#</th><th>command</th>"
            "<th>result</th><th>duration</th><th>notes</th></tr>" + "".join(rows) + "</table></details>")


def write_report(session: Session, out: str | Path) -> Path:
    """Write ``<out>/index.html`` and its PNGs; returns the HTML's path."""
    out = ensure_dir(out)
    scene = session.scene
    cfg = session.config
    tol_m, tol_rad = cfg.execution.position_tolerance_m, cfg.execution.angle_tolerance_rad
    goal_png = _goal_figure(session, scene, out / "goal.png")
    times = [_step_times(s) for s in session.steps]
    timeline = draw.timeline_figure(times, out / "timeline.png") if session.steps else None
    s = session.summary
    outcome = session.outcome
    cls = "ok" if outcome == "success" else "bad"
    kv = [("outcome", f"<span class='{cls}'>{html.escape(outcome)}</span>"
                      + "".join(f" — {html.escape(v)}" for v in ((s.stopped, s.error) if s else ()) if v)),
          ("started", html.escape(session.start.started)),
          ("steps / actions", f"{len(session.steps)} / {session.actions}"
                              + (f" (a step was cut off: {session.partial_step})" if session.partial_step is not None
                                 else "")),
          ("duration", _fmt_s(session.duration_s)),
          ("planner", f"{html.escape(cfg.loop.planner)}, budget {cfg.planning.budget_s} s, {cfg.planning.workers} workers"),
          ("perception", f"{html.escape(cfg.perception.segmenter)} segmenter, {cfg.perception.resolution_m * 1e3:g} "
                         f"mm/px; camera {cfg.camera.width}×{cfg.camera.height}"),
          ("tolerance", f"{tol_m * 1e3:g} mm, {math.degrees(tol_rad):g}°"),
          ("software", f"remp-robot {html.escape(session.start.version or '')}"),
          ("file", html.escape(str(session.path)) + (" <span class='bad'>(truncated)</span>" if session.truncated
                                                     else ""))]
    tot = {k: sum(float(t.get(k) or 0.0) for t in times) for k in ("look_s", "perceive_s", "plan_s", "act_s")}
    robot = sum(float(t.get("robot_time_s") or 0.0) for t in times)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>session {html.escape(session.name)}</title>"
             f"<style>{CSS}</style></head><body>",
             f"<h1>Session {html.escape(session.name)}</h1>",
             "<table class='kv'>" + "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in kv) + "</table>"]
    if goal_png:
        parts.append(f"<h2>Goal</h2><img src='{goal_png.name}' alt='goal' style='max-width:560px'>")
    if timeline:
        parts.append("<h2>Timeline</h2>"
                     f"<p class='muted'>survey moves and grabs {tot['look_s'] - tot['perceive_s']:.1f} s, perception "
                     f"{tot['perceive_s']:.1f} s, planning {tot['plan_s']:.1f} s, motion {tot['act_s']:.1f} s wall "
                     f"({robot:.1f} s robot time)</p><img src='{timeline.name}' alt='timeline'>")
    parts.append("<h2>Steps</h2>")
    for st in session.steps:
        png = _step_figure(session, scene, st, out / f"step-{st.index:02d}.png")
        a = st.action
        if a is not None and a.status is not None:
            act = (f"executed <b>{html.escape(a.primitive)} {html.escape(a.object)}</b>: "
                   f"<span class='{'ok' if a.status == 'ok' else 'bad'}'>{html.escape(a.status)}</span>"
                   f"{' — ' + html.escape(a.message) if a.message else ''}, robot time {_fmt_s(a.robot_time_s)}")
        else:
            act = "no action"
        plan = ""
        if st.plan_msg is not None:
            p = st.plan
            plan = (f"planned {p.n_actions} actions with {html.escape(p.planner)} in "
                    f"{_fmt_s(st.step_msg.timings_s.get('plan_s'))} (seed {st.plan_msg.seed}"
                    f"{'' if p.solved else ', not solved'}); ")
        t = _step_times(st)
        parts.append(f"<div class='step'><h3>Step {st.index}</h3><p>{plan}{act}. <span class='muted'>look "
                     f"{_fmt_s(t['look_s'])} (perception {_fmt_s(t['perceive_s'])})"
                     f"{', act ' + _fmt_s(t['act_s']) if t['act_s'] else ''}</span></p>"
                     f"<img src='{png.name}' alt='step {st.index}'>{_errors_table(st, tol_m, tol_rad)}"
                     f"{_commands_table(st)}</div>")
    if s and s.objects:
        parts.append("<h2>Final errors</h2><table><tr><th>object</th><th>position</th><th>angle</th></tr>" + "".join(
            f"<tr><td>{html.escape(k)}</td><td>{v.position_m * 1e3:.2f} mm</td>"
            f"<td>{math.degrees(v.angle_rad):.2f}°</td></tr>" for k, v in s.objects.items()) + "</table>")
    parts.append("</body></html>")
    return atomic_write(out / "index.html", "\n".join(parts))
