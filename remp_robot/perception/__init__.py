"""Perception: one RGB-D frame (``remp-frame/1``) to the objects on the table.

Modules, one job each: :mod:`.cloud` (back-projection), :mod:`.table` (plane fit,
open3d), :mod:`.ortho` (top-down view), :mod:`.segment` (segmenter interface and
registry; :mod:`.seg_depth`, :mod:`.seg_sam`), :mod:`.polygons` (outlines and poses),
:mod:`.registration` (known footprint to a new view), :mod:`.appearance` (what a top
looks like: it settles near-symmetric turns), :mod:`.association` (start view to goal
view), :mod:`.tracking` (later looks: the known outlines searched for where they are
expected), :mod:`.pipeline` (:func:`perceive`).  Torch and SAM are optional.
"""
from remp_robot.perception.association import Association, Match, associate
from remp_robot.perception.errors import (AmbiguousMatchError, AssociationError, BadFrameError, ExtraObjectError,
                                          MissingDependencyError, MissingObjectError, PerceptionError)
from remp_robot.perception.pipeline import PerceivedScene, perceive
from remp_robot.perception.polygons import PerceivedObject
from remp_robot.perception.registration import Registration, register_mask, register_object, rotational_symmetry
from remp_robot.perception.segment import Segmentation, make_segmenter, register_segmenter, segmenter_names
from remp_robot.perception.tracking import Track, observe_known, track

__all__ = [
    "AmbiguousMatchError", "Association", "AssociationError", "BadFrameError", "ExtraObjectError", "Match",
    "MissingDependencyError", "MissingObjectError", "PerceivedObject", "PerceivedScene", "PerceptionError",
    "Registration", "Segmentation", "associate", "make_segmenter", "perceive", "register_mask", "register_object",
    "register_segmenter", "rotational_symmetry", "segmenter_names", "Track", "observe_known", "track",
]
