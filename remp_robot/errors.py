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


class MissingExtraError(InputError):
    """An optional part of remp-robot is used without the packages of its install extra."""


def missing_extra(what: str, packages: str, extra: str) -> str:
    """One line: what needs which packages, and the ``pip install`` that adds them
    (extras in pyproject.toml: ``lab``, ``cluster``, ``sam``; ``dev`` has them all)."""
    return f"{what} needs {packages}, which is not installed: pip install 'remp-robot[{extra}]'"


def require_modules(modules: tuple[str, ...], what: str, packages: str, extra: str) -> None:
    """Raise :class:`MissingExtraError` unless every module can be imported."""
    import importlib.util

    if any(importlib.util.find_spec(m) is None for m in modules):
        raise MissingExtraError(missing_extra(what, packages, extra))
