"""``remp-robot generate --objects A..B --per-size K --seed S --out DIR``: random feasible cases."""
from __future__ import annotations

import math
import re
from pathlib import Path

import typer
from rich.progress import Progress, TextColumn

from remp_robot.cli.common import fail_input, finish, setup_logging, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import Json, Verbose
from remp_robot.model.files import ensure_dir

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
    per_size: int = typer.Option(5, "--per-size", metavar="K", min=1, help="cases per object count"),
    seed: int = typer.Option(0, "--seed", help="random seed (cases are deterministic per seed)"),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="folder for gen-<n>.<k>.json"),
    push_fraction: float = typer.Option(1 / 3, "--push-fraction", metavar="F", min=0.0, max=1.0,
                                        help="share of push-only objects (rounded per case)"),
    coverage: str = typer.Option("0.15..0.30", "--coverage", metavar="LO..HI",
                                 help="total footprint area / table area, drawn per case"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Random feasible cases like the paper's (witness solutions go to DIR/witness/).

    Each case is built backwards from a valid goal state by random valid actions, so the
    reversed actions solve it; trivial cases (no dependency cycle and fewer than
    ceil(n/2) goal-start overlaps) are rejected.  Exit 1 if some size could not be
    generated.
    """
    from remp_robot.planning.generator import GenerationError, GeneratorConfig, generate_cases

    setup_logging(verbose)
    try:
        sizes = parse_range(objects)
    except ValueError as e:
        fail_input(str(e))
    try:
        lo, hi = (float(v) for v in coverage.split(".."))
    except ValueError:
        lo = hi = math.nan
    if not (0.0 < lo <= hi <= 0.6):
        fail_input(f"--coverage {coverage!r}: expected LO..HI with 0 < LO <= HI <= 0.6")
    cfg = GeneratorConfig(push_fraction=push_fraction, coverage=(lo, hi))
    if out.exists() and not out.is_dir():
        fail_input(f"--out {out}: exists and is not a folder")
    ensure_dir(out)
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
            generate_cases(sizes, per_size, seed, out, cfg, on_case=on_case)
        except GenerationError as e:
            error = str(e)
    payload = {"cases": written, "witnesses": witnesses, "error": error}
    human = "\n".join(written) + (f"\nerror: {error}" if error else "")
    finish(payload, as_json, human, ok=not error)
