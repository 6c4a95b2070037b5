"""The geometric rules of a ``remp-scene/1`` case: start and goal are valid states."""
from __future__ import annotations

from pathlib import Path

from remp_robot.errors import SceneFormatError
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.model.io import read_scene_structure
from remp_robot.model.scene import Scene


def scene_rule_breaks(scene: Scene) -> list[str]:
    """Every geometric rule the case breaks, one sentence each (empty when valid)."""
    model = CollisionModel(scene, Rules.formats())
    errors = []
    ids = scene.ids
    for which, state in (("start", scene.start_state), ("goal", scene.goal_state)):
        for i, j in model.state_conflicts(state):
            if j < 0:
                errors.append(f"object {ids[i]!r}: footprint off the table at {which}")
            else:
                errors.append(f"object {ids[i]!r}: overlaps object {ids[j]!r} at {which}")
    return errors


def validated(scene: Scene, source: str) -> Scene:
    errors = scene_rule_breaks(scene)
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise SceneFormatError(f"{source}: {errors[0]}{more}")
    return scene


def load_scene(path: str | Path) -> Scene:
    """Read a scene file and check every rule of ``remp-scene/1``.

    Raises :class:`SceneFormatError` with one line naming the file, the object and the
    rule broken.
    """
    return validated(read_scene_structure(path), str(path))

