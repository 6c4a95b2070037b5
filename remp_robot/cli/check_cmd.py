"""``remp-robot check SCENE [PLAN]``: validate a case, and a plan against it."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from remp_robot.cli.common import finish
from remp_robot.cli.main import app
from remp_robot.cli.options import Json
from remp_robot.errors import PlanFormatError, SceneFormatError
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import scene_rule_breaks
from remp_robot.model.io import plan_from_dict, read_json, scene_from_dict


@app.command("check")
def check(
    scene_path: Path = typer.Argument(..., metavar="SCENE", help="remp-scene/1 file"),
    plan_path: Optional[Path] = typer.Argument(None, metavar="PLAN", help="remp-plan/1 file"),
    as_json: Json = False,
):
    """Validate a case, and a plan against it (the rules of formats.md)."""
    # A file that cannot be read as JSON is bad input (exit 2, by common.guard); a document that
    # breaks a rule of the format is the verdict this command exists for (valid: false, exit 1).
    doc = read_json(scene_path, SceneFormatError)
    try:
        scene = scene_from_dict(doc, str(scene_path))
        errors = [f"scene: {e}" for e in scene_rule_breaks(scene)]
    except SceneFormatError as e:
        scene, errors = None, [f"scene: {e}"]
    reached = None
    if plan_path is not None:
        plan_doc = read_json(plan_path, PlanFormatError)
        try:
            plan = plan_from_dict(plan_doc, str(plan_path))
        except PlanFormatError as e:
            plan, errors = None, [*errors, f"plan: {e}"]
        if not errors:
            verdict = check_plan(scene, plan)
            errors.extend(verdict.errors)
            reached = verdict.reached_goal
        else:
            reached = False
    valid = not errors
    ok = valid and (reached is None or reached)
    human = "valid" if valid else "invalid:\n  " + "\n  ".join(errors)
    if reached is not None:
        human += f"\nreached goal: {'yes' if reached else 'no'}"
    finish({"valid": valid, "reached_goal": reached, "errors": errors}, as_json, human, ok)
