"""Errors a user can cause.  The CLI turns them into one line on stderr and exit code 2."""
from __future__ import annotations


class InputError(Exception):
    """Bad input: an unreadable or rule-breaking file, a bad option value.

    The message is a complete, single-line sentence meant for the user; it names the
    file and, where it applies, the object and the rule that was broken.
    """


class SceneFormatError(InputError):
    """A ``remp-scene/1`` document breaks a rule of the format."""


class PlanFormatError(InputError):
    """A ``remp-plan/1`` document cannot be read as a plan."""


class ConfigError(InputError):
    """A configuration file or override is invalid."""
