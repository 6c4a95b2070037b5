"""Record a loop run in the PyBullet cell without the CLI (the sample session, the tests).

    python -m remp_robot.session.simrun CASE.json OUT_DIR [--set k=v ...] [--jpeg]

captures the goal photo from the case's goal state, runs the percept-plan-act loop from
its start with a :class:`SessionRecorder` on ``on_step``, and closes the session with
the outcome (what ``remp-robot run --record DIR`` does through the CLI).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from remp_robot.config import Config, load_config
from remp_robot.session.recorder import SessionRecorder


def record_sim_run(case: str | Path, out_dir: str | Path, cfg: Config, *, seed: int | None = None,
                   color_format: str = "png", jpeg_quality: int = 90, calibration_dir: str | Path | None = None,
                   fsync: bool = True, strict: bool = True):
    """Run the loop on ``case`` in the sim and record it to ``out_dir``; returns
    ``(LoopResult, SessionRecorder)``."""
    from remp_robot.backends.cell import make_cell
    from remp_robot.geometry.scene_rules import load_scene
    from remp_robot.loop.observe import run_on_cell, sim_goal_view

    seed = cfg.seed if seed is None else seed
    scene = load_scene(case)
    goal_view = sim_goal_view(scene, cfg, cfg.seed + 1)[1].view  # as `capture` does
    rec = SessionRecorder(out_dir, cfg, name=scene.name, goal_view=goal_view, workspace=scene.workspace,
                          declared=scene, seed=seed, color_format=color_format, jpeg_quality=jpeg_quality,
                          calibration_dir=calibration_dir, fsync=fsync, strict=strict,
                          meta={"backend": "sim", "case": str(case)})
    try:
        with make_cell("sim", cfg, scene=scene, seed=seed) as cell:
            result = run_on_cell(cell, cfg, goal_view, declared=scene, name=scene.name, seed=seed, recorder=rec)
    finally:
        rec.close(error="the run did not finish")  # a no-op once run_on_cell closed it
    return result, rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("out")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--jpeg", action="store_true", help="JPEG colour frames (smaller; default PNG)")
    ap.add_argument("--no-fsync", action="store_true")
    args = ap.parse_args(argv)
    cfg = load_config(None, args.overrides)
    result, rec = record_sim_run(args.case, args.out, cfg, color_format="jpeg" if args.jpeg else "png",
                                 fsync=not args.no_fsync)
    print(json.dumps({**result.to_json(), "session": str(rec.dir)}))
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
