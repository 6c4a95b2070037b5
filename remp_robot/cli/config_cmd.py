"""``remp-robot config show``: the merged config, each key with the layer it came from."""
from __future__ import annotations

import json

import typer

from remp_robot.cli.common import Typer, finish
from remp_robot.cli.main import app
from remp_robot.cli.options import CellName, ConfigFile, Json, Overrides, Verbose, setup_loaded
from remp_robot.config import DEFAULTS, LoadedConfig

config_app = Typer(name="config", help="The configuration: defaults, cell profile, --config files and --set.",
                   no_args_is_help=True)
app.add_typer(config_app, name="config")


def _flat(data: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in data.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def describe(loaded: LoadedConfig, all_keys: bool = False) -> str:
    """One line per key, ``key: value  (source)``; the defaults only with ``all_keys``."""
    flat = _flat(loaded.config.model_dump(mode="json"))
    lines = []
    if loaded.cell is not None:
        lines.append(f"cell profile {loaded.cell.name}: {loaded.cell.dir}/")
    for f in loaded.fragments:
        if f.provenance:
            lines.append(f"  {f.source}: {provenance_line(f.provenance)}")
    width = max(map(len, flat))
    shown = 0
    for key, value in flat.items():
        src = loaded.sources.get(key, DEFAULTS)
        if src == DEFAULTS and not all_keys:
            continue
        shown += 1
        lines.append(f"{key.ljust(width)}  {json.dumps(value)}  ({src})")
    if not all_keys:
        lines.append(f"{len(flat) - shown} other keys at their defaults (configs/default.yaml; --all lists them)")
    return "\n".join(lines)


def provenance_line(prov: dict) -> str:
    """A calibration's date and figures in one line."""
    parts = [str(prov.get("kind", "")), str(prov.get("date", "undated"))]
    if prov.get("quality"):
        parts.append(str(prov["quality"]))
    return ", ".join(p for p in parts if p)


@config_app.command("show")
def show(
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    all_keys: bool = typer.Option(False, "--all", help="also list the keys at their defaults"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Print the merged config and the file each key came from (defaults, the cell
    profile's files, each --config in order, then --set)."""
    loaded = setup_loaded(verbose, config, overrides, cell=cell)
    payload = {"config": loaded.config.model_dump(mode="json"), "sources": loaded.sources,
               "cell": {"name": loaded.cell.name, "dir": str(loaded.cell.dir)} if loaded.cell else None,
               "calibrations": loaded.calibrations(), "provenance": loaded.provenance()}
    finish(payload, as_json, describe(loaded, all_keys))
