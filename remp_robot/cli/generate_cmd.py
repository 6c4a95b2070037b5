"""``remp-robot generate --objects A..B --per-size K --seed S --out DIR``: random feasible cases."""
from __future__ import annotations

import re
from pathlib import Path

import typer
from rich.progress import Progress, TextColumn

from remp_robot.cli.common import EXIT_FAILED, EXIT_OK, emit, fail_input, setup_logging, stderr
from remp_robot.cli.main import app

_RANGE = re.compile(r"^\s*(\d+)\s*(?:\.\.\s*(\d+)\s*)?$")
MAX_OBJECTS = 16


def parse_range(text: str) -> range:
    """``"4..8"`` -> 4, 5, 6, 7, 8; ``"5"`` -> 5.  Bad input raises ``ValueError`` (one line)."""
    m = _RANGE.match(text)
    if not m:
        raise ValueError(f"--objects {text!r}: expected A..B (e.g. 4..8) or one number")
    lo = int(m.group(1))
    hi = int(m.group(2)) if m.group(2) is not None else lo
    if lo < 1 or hi < lo:
        raise ValueError(f"--objects {text!r}: need 1 <= A <= B")
    if hi > MAX_OBJECTS:
        raise ValueError(f"--objects {text!r}: at most {MAX_OBJECTS} objects fit the table")
    return range(lo, hi + 1)


@app.command("generate")
def generate(
    objects: str = typer.Option(..., "--objects", metavar="A..B", help="object counts, e.g. 4..8"),
    per_size: int = typer.Option(5, "--per-size", metavar="K", help="cases per object count"),
    seed: int = typer.Option(0, "--seed", help="random seed (cases are deterministic per seed)"),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="folder for gen-<n>.<k>.json"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="more logging on stderr"),
):
    """Random feasible cases like the paper's (witness solutions go to DIR/witness/).

    Each case is built backwards from a valid goal state by random valid actions, so the
    reversed actions solve it; trivial cases (no dependency cycle and fewer than
    ceil(n/2) goal-start overlaps) are rejected.  Exit 1 if some size could not be
    generated.
    """
    from remp_robot.planning.generator import GenerationError, generate_cases

    setup_logging(verbose)
    try:
        sizes = parse_range(objects)
    except ValueError as e:
        fail_input(str(e))
    if per_size < 1:
        fail_input(f"--per-size {per_size}: must be at least 1")
    if out.exists() and not out.is_dir():
        fail_input(f"--out {out}: exists and is not a folder")
    written: list[str] = []
    witnesses: list[str] = []
    error = None
    with Progress(*Progress.get_default_columns(), TextColumn("{task.fields[last]}"),
                  console=stderr, transient=True) as bar:
        task = bar.add_task("generating", total=len(sizes) * per_size, last="")

        def on_case(w) -> None:
            written.append(str(w.path))
            witnesses.append(str(w.witness_path))
            bar.update(task, advance=1, last=w.path.name)

        try:
            generate_cases(sizes, per_size, seed, out, on_case=on_case)
        except GenerationError as e:
            error = str(e)
    payload = {"cases": written, "witnesses": witnesses, "error": error}
    human = "\n".join(written) + (f"\nerror: {error}" if error else "")
    emit(payload, as_json, human)
    raise typer.Exit(EXIT_FAILED if error else EXIT_OK)
