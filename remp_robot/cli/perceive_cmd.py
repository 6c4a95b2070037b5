"""``remp-robot perceive FRAME_DIR``: the objects seen in one ``remp-frame/1`` frame."""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Tuple

import typer

from remp_robot.cli.common import fail_input, finish
from remp_robot.cli.main import app
from remp_robot.cli.options import ConfigFile, Json, Overrides, Segmenter, Verbose, setup


@app.command("perceive")
def perceive_cmd(
    frame_dir: Path = typer.Argument(..., metavar="FRAME_DIR", help="remp-frame/1 folder"),
    segmenter: Segmenter = None,
    workspace: Optional[Tuple[float, float]] = typer.Option(None, "--workspace", metavar="W D",
                                                            help="workspace width and depth, metres (default: cell.workspace_size_m)"),
    as_json: Json = False,
    config: ConfigFile = None,
    overrides: Overrides = [],
    verbose: Verbose = 0,
):
    """Perceive the objects on the table in one RGB-D frame: outlines, poses, heights, colours."""
    from remp_robot.model.frame import read_frame
    from remp_robot.perception.pipeline import perceive

    cfg = setup(verbose, config, overrides, *([f"perception.segmenter={segmenter}"] if segmenter else []))
    w, d = workspace if workspace is not None else cfg.cell.workspace_size_m
    if not (w > 0 and d > 0):
        fail_input(f"--workspace {w} {d}: width and depth must be positive")
    scene = perceive(read_frame(frame_dir), (w, d), cfg)
    lines = [f"{len(scene.objects)} objects ({scene.segmentation.segmenter} segmenter, "
             f"{scene.timings_s['total']:.2f} s):"]
    for i, o in enumerate(scene.objects):
        x, y, th = o.pose
        lines.append(f"  {i}: {o.color} at x={x:.4f} y={y:.4f} theta={th:+.4f} rad, height {o.height_m * 1000:.1f} mm, "
                     f"{len(o.polygon)} vertices, {o.area_m2 * 1e4:.1f} cm2")
    finish(scene.to_json(), as_json, "\n".join(lines))
