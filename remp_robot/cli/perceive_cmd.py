"""``remp-robot perceive FRAME_DIR``: the objects seen in one ``remp-frame/1`` frame."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Tuple

import typer

from remp_robot.cli.common import EXIT_OK, emit, fail_input
from remp_robot.cli.main import app
from remp_robot.errors import InputError


@app.command("perceive")
def perceive_cmd(
    frame_dir: Path = typer.Argument(..., metavar="FRAME_DIR", help="remp-frame/1 folder"),
    segmenter: Optional[str] = typer.Option(None, "--segmenter", help="depth | sam (default: perception.segmenter)"),
    workspace: Optional[Tuple[float, float]] = typer.Option(None, "--workspace", metavar="W D",
                                                            help="workspace width and depth, metres (default: cell.workspace_size_m)"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML config overriding the defaults"),
    set_: List[str] = typer.Option([], "--set", help="override one key: section.key=value"),
):
    """Perceive the objects on the table in one RGB-D frame: outlines, poses, heights, colours."""
    from remp_robot.config import load_config, with_overrides
    from remp_robot.model.frame import read_frame
    from remp_robot.perception.pipeline import perceive

    try:
        cfg = load_config(config, set_)
        if segmenter is not None:
            cfg = with_overrides(cfg, {"perception": {"segmenter": segmenter}})
        w, d = workspace if workspace is not None else cfg.cell.workspace_size_m
        if not (w > 0 and d > 0):
            raise InputError(f"--workspace {w} {d}: width and depth must be positive")
        frame = read_frame(frame_dir)
        scene = perceive(frame, (w, d), cfg)
    except InputError as e:
        fail_input(str(e))
    lines = [f"{len(scene.objects)} objects ({scene.segmentation.segmenter} segmenter, "
             f"{scene.timings_s['total']:.2f} s):"]
    for i, o in enumerate(scene.objects):
        x, y, th = o.pose
        lines.append(f"  {i}: {o.color} at x={x:.4f} y={y:.4f} theta={th:+.4f} rad, height {o.height_m * 1000:.1f} mm, "
                     f"{len(o.polygon)} vertices, {o.area_m2 * 1e4:.1f} cm2")
    emit(scene.to_json(), as_json, "\n".join(lines))
    raise typer.Exit(EXIT_OK)
