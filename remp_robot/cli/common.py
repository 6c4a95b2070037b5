"""Conventions shared by every verb (see shared cli.md).

Exit 0 on success, 1 when the work was done but failed, 2 on bad input or usage (one
line on stderr).  ``--json`` prints exactly one JSON object on stdout; logs and progress
go to stderr.
"""
from __future__ import annotations

import contextlib
import json
import logging
import sys
from typing import Any, NoReturn

import typer
from rich.console import Console

from remp_robot.errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2

stderr = Console(stderr=True)


def fail_input(message: str) -> NoReturn:
    """One clear line on stderr and exit code 2."""
    print(f"remp-robot: error: {message}", file=sys.stderr)
    raise typer.Exit(EXIT_INPUT)


def emit(payload: dict[str, Any], as_json: bool, human: str | None = None) -> None:
    """Print the command's result: one JSON object on stdout (numpy values as numbers and
    lists, anything else JSON has no type for as its text), or a human summary."""
    from remp_robot.model.jsonable import jsonable

    if as_json:
        sys.stdout.write(json.dumps(jsonable(payload), default=str) + "\n")
        sys.stdout.flush()
    elif human is not None:
        print(human)


def finish(payload: dict[str, Any], as_json: bool, human: str | None = None, ok: bool = True) -> NoReturn:
    """:func:`emit` the result, then exit 0, or 1 when the work was done but failed."""
    emit(payload, as_json, human)
    raise typer.Exit(EXIT_OK if ok else EXIT_FAILED)


def setup_logging(verbose: int) -> None:
    """Logging on stderr at ``-v`` (info) / ``-vv`` (debug), else warnings only.  The
    stderr handler has the level itself, so a logger turned up for a file (see
    :func:`log_to_file`) does not reach the terminal."""
    level = max(logging.WARNING - 10 * verbose, logging.DEBUG)
    logging.basicConfig(level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.StreamHandler) and not isinstance(handler, logging.FileHandler):
            handler.setLevel(level)


@contextlib.contextmanager
def log_to_file(path, logger: str = "remp_robot", level: int = logging.INFO):
    """``logger``'s records from ``level`` up also go to the file ``path`` while inside
    (a session's ``run.log``: the drivers' words and the robot library's own lines)."""
    log = logging.getLogger(logger)
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setLevel(level)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    old = log.level
    log.addHandler(handler)
    if log.getEffectiveLevel() > level:
        log.setLevel(level)
    try:
        yield path
    finally:
        log.removeHandler(handler)
        log.setLevel(old)
        handler.close()


def check_planners(names) -> None:
    """Exit 2 naming the valid planners when a name is none of them."""
    from remp_robot.planning.api import planner_names

    known = planner_names()
    for name in names:
        if name not in known:
            fail_input(f"unknown planner {name!r} (valid: {', '.join(known) or 'none registered'})")


def guard(fn):
    """Turn :class:`InputError` raised inside a verb into exit code 2 with one line."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except InputError as e:
            fail_input(str(e))

    return wrapper


class Typer(typer.Typer):
    """A typer app whose every command is :func:`guard` ed."""

    def command(self, *args, **kwargs):
        register = super().command(*args, **kwargs)
        return lambda fn: register(guard(fn))
