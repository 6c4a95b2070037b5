"""Errors of perception.  All are :class:`~remp_robot.errors.InputError`: the CLI turns
them into one line on stderr and exit code 2."""
from __future__ import annotations

from remp_robot.errors import InputError


class PerceptionError(InputError):
    """Perception cannot give an answer from this input."""


class BadFrameError(PerceptionError):
    """The frame cannot be perceived: no camera pose, no depth, no table in view."""


class MissingDependencyError(PerceptionError):
    """An optional package that the chosen method needs is not installed."""


class AssociationError(PerceptionError):
    """Objects of two views cannot be matched one to one."""


class MissingObjectError(AssociationError):
    """An object of the start view has no counterpart in the goal view."""


class ExtraObjectError(AssociationError):
    """The goal view holds an object that is not in the start view."""


class AmbiguousMatchError(AssociationError):
    """Two or more objects fit the same counterpart about equally well."""
