"""``replay``, ``report`` and ``sessions``: recorded sessions offline (issue 7).

``replay SESSION``: perception and planning again on the recorded frames, what differs
(exit 1 when anything does).  ``report SESSION --out DIR``: HTML + PNGs.  ``sessions
[DIR]``: the recordings under DIR (default ``recordings``).  A missing, corrupt or
cut-off-before-the-first-record session is bad input (exit 2, one line).
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from remp_robot.cli.common import finish, setup_logging, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import Json, Live, Session, Verbose


@app.command("replay")
def replay(
    session: Session,
    config: Optional[List[Path]] = typer.Option(None, "--config", metavar="YAML",
                                                help="YAML keys to change from the recorded config (repeatable, "
                                                     "merged in order)"),
    overrides: List[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                        help="section.key=value on top of the recorded config (repeatable)"),
    no_plan: bool = typer.Option(False, "--no-plan", help="perception only; do not plan again"),
    tol_m: float = typer.Option(0.002, "--tol-m", min=0.0, help="pose differences up to this are equal (m)"),
    tol_rad: float = typer.Option(0.02, "--tol-rad", min=0.0, help="angle differences up to this are equal (rad)"),
    live: Live = None,
    speed: float = typer.Option(1.0, "--speed", min=0.01, max=100.0,
                                help="with --live: play the session this many times as fast as it was recorded"),
    wait_viewer: float = typer.Option(30.0, "--wait-viewer", min=0.0, max=3600.0,
                                      help="with --live: wait up to this long (s) for a viewer to subscribe "
                                           "before playing; 0 plays at once"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Re-run perception and planning on a recorded session; report what differs.  With
    ``--live`` the session's own channels are also played to a Foxglove live view at their
    recorded pace (``--speed`` times as fast), from when a viewer subscribes (``--wait-viewer``
    bounds the wait), and the command ends once the whole session was played."""
    from remp_robot.session.reader import read_session
    from remp_robot.config import load_config
    from remp_robot.session.replay import replay_session

    setup_logging(verbose)
    s = read_session(session)
    cfg = load_config(config, overrides, base=s.config)  # the recorded config, then --config, then --set

    def show(row: dict) -> None:
        stderr.print(f"step {row['step']}: {row.get('objects', ['?', '?'])[1]} objects, perception "
                     f"{row.get('perceive_s', 0):.2f} s"
                     + (f", planned in {row['plan_s']:.1f} s" if "plan_s" in row else ""))

    from contextlib import nullcontext

    from remp_robot.cli.loop_cmds import announce_live
    from remp_robot.session.feed import live_feed
    from remp_robot.session.playback import Playback

    with live_feed(live, "remp-robot replay", announce_live(as_json), channels=False) as feed:
        playing = Playback(feed.context, s.path, speed, wait_viewer) if live is not None else None
        if playing is not None and wait_viewer > 0:
            stderr.print(f"live view: playing from when a viewer subscribes (waiting up to {wait_viewer:g} s)")
        with playing if playing is not None else nullcontext():
            result = replay_session(s, cfg, plan=not no_plan, tol_m=tol_m, tol_rad=tol_rad,
                                    progress=None if as_json else show)
            if playing is not None:
                bound = wait_viewer + (s.duration_s or 60.0) / speed + 30.0
                if not playing.wait(bound):
                    stderr.print(f"live view: the session did not finish playing within {bound:.0f} s; stopped")
    payload = result.to_json()
    if playing is not None:
        payload["played"] = {"messages": playing.sent, "of": playing.total, "watched": bool(playing.watched)}
    if result.ok:
        human = f"replayed {result.steps} steps: no differences beyond {tol_m * 1e3:g} mm / {tol_rad:g} rad"
    else:
        human = (f"replayed {result.steps} steps: {len(result.differences)} differences\n  "
                 + "\n  ".join(f"step {d.step}: {d.kind}: {d.message}" for d in result.differences))
    if result.config_changes:
        human += "\nconfig changes: " + ", ".join(f"{k} {a} -> {b}" for k, (a, b) in result.config_changes.items())
    if s.truncated:
        human += f"\nnote: the session file is truncated ({s.note or 'no footer'})"
    if playing is not None:
        human += (f"\nlive view: played {playing.sent} of {playing.total} messages"
                  + ("" if playing.watched else " (no viewer had subscribed)"))
    finish(payload, as_json, human, result.ok)


@app.command("report")
def report(
    session: Session,
    out: Path = typer.Option(..., "--out", help="folder for index.html and its PNGs"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Write an HTML page (and PNGs) of a session: views, masks, plans, timeline."""
    from remp_robot.session.reader import read_session
    from remp_robot.session.report import write_report

    setup_logging(verbose)
    s = read_session(session)
    path = write_report(s, out)
    finish({"path": str(path), "steps": len(s.steps), "outcome": s.outcome}, as_json, f"report -> {path}")


@app.command("sessions")
def sessions(
    root: Path = typer.Argument(Path("recordings"), metavar="[DIR]", help="where the recordings are"),
    as_json: Json = False,
):
    """List the recorded sessions under DIR with outcome, steps and duration."""
    from remp_robot.session.reader import list_sessions

    found = list_sessions(root)
    lines = [f"{'started':25} {'outcome':12} {'steps':>5} {'actions':>7} {'duration':>9}  path"]
    for s in found:
        dur = "" if s.duration_s is None else f"{s.duration_s:.1f} s"
        lines.append(f"{str(s.started or ''):25} {s.outcome:12} {s.steps:5d} {s.actions:7d} {dur:>9}  {s.path}")
    if not found:
        lines = [f"no sessions under {root}"]
    finish({"sessions": [s.to_json() for s in found], "root": str(root)}, as_json, "\n".join(lines))
