"""Plain values of the REMP problem and their interchange formats."""
from remp_robot.model.pose import wrap_angle, angle_diff
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.model.plan import Action, Plan

__all__ = [
    "Action", "ObjectSpec", "Plan", "Primitive", "Scene", "Workspace", "angle_diff", "wrap_angle",
]
