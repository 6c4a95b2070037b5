"""Entry point of ``remp-robot``: registers every verb on one typer app."""
from __future__ import annotations

import os
import sys

import typer

from remp_robot import __version__
from remp_robot.cli.common import Typer

app = Typer(
    name="remp-robot",
    help="Tabletop rearrangement with pick-n-place and push: plan, check, benchmark.",
    no_args_is_help=True,
    add_completion=True,   # --install-completion / --show-completion (bash, zsh, fish, PowerShell)
    context_settings={"help_option_names": ["-h", "--help"]},  # inherited by every verb
    pretty_exceptions_enable=False,
)


def _version(value: bool):
    if value:
        print(f"remp-robot {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    """remp-robot: percept-plan-act rearrangement with multiple manipulation primitives."""


def _register() -> None:
    # Each verb lives in its own module and adds itself to ``app``.
    from remp_robot.cli import verbs  # noqa: F401


def main() -> None:
    from typer._click import exceptions as click_exc  # typer >= 0.20 (pyproject) vendors click here

    _register()
    try:
        from remp_robot.session.feed import live_default

        code = app(args=live_default(sys.argv[1:]), standalone_mode=False)
    except SystemExit as e:
        code = e.code
    except click_exc.NoArgsIsHelpError:
        code = 2
    except click_exc.ClickException as e:
        print(f"remp-robot: error: {e.format_message()}", file=sys.stderr)
        code = 2
    except (typer.Abort, KeyboardInterrupt):
        print("remp-robot: aborted", file=sys.stderr)
        code = 130
    except typer.Exit as e:
        code = e.exit_code
    if not isinstance(code, int):
        code = 0 if code is None else 2
    sys.stdout.flush()
    sys.stderr.flush()
    # OMPL's nanobind bindings print "leaked instance" lines at interpreter exit; skip
    # the interpreter teardown once all output is flushed.
    os._exit(code)


if __name__ == "__main__":
    # Run through the package module so that verbs register on the same app object.
    from remp_robot.cli.main import main as _main

    _main()
