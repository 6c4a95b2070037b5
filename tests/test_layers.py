"""The import layers (docs/design.md), read from the source with ast, lazy imports included.

    errors, procs <- config <- model <- geometry <- planning, perception
    backends (interfaces, commands, safety, dry run, cell registry) <- backends/sim, backends/ur
    backends/sim <- emulator (the lab cell's far side: never the lab cell's own client code)
    execution <- loop <- session, bench <- cli (the top: nothing imports it but ``__main__``)

A package may import its own layer and the layers below it, never one above; the lab
cell's code imports nothing of the simulator; calibration code that needs no robot
imports no pybullet.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "remp_robot"
BACKEND_BASE = {"backends", "backends.interfaces", "backends.commands", "backends.safety", "backends.dryrun",
                "backends.cell"}
BASE = {"errors", "procs", "config", "model"}

# layer -> the remp_robot modules (prefixes) it may import besides itself
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "procs": set(),
    "config": {"errors", "model"},  # model.files: the atomic write of a calibration into a profile
    "model": {"errors"},
    "geometry": BASE,
    "planning": BASE | {"geometry"},
    "perception": BASE | {"geometry"},
    "backends": BASE | BACKEND_BASE,
    "backends.sim": BASE | BACKEND_BASE | {"geometry"},
    "backends.ur": BASE | BACKEND_BASE,
    "execution": BASE | BACKEND_BASE | {"geometry"},
    "calibration": BASE | BACKEND_BASE | {"execution", "geometry", "perception"},
    "loop": BASE | BACKEND_BASE | {"geometry", "planning", "perception", "execution"},
    "session": BASE | BACKEND_BASE | {"geometry", "planning", "perception", "execution", "loop"},
    "bench": BASE | BACKEND_BASE | {"geometry", "planning", "perception", "execution", "loop", "session"},
    "emulator": BASE | BACKEND_BASE | {"geometry", "backends.sim"},
    "cli": BASE | BACKEND_BASE | {"geometry", "planning", "perception", "execution", "loop", "session", "bench",
                                  "calibration", "emulator", "backends.sim", "backends.ur"},
}


def _module(path: Path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(parts)


def _layer(mod: str) -> str:
    for name in sorted(ALLOWED, key=len, reverse=True):
        if mod == name or mod.startswith(name + "."):
            return name
    return mod.split(".")[0]


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def _breaks() -> list[str]:
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        mod = _module(path)
        layer = _layer(mod)
        if layer not in ALLOWED:
            continue  # the top-level package and ``__main__`` may import anything
        allowed = ALLOWED[layer] | {layer}
        for line, name in _imports(path):
            if not name.startswith("remp_robot."):
                continue
            target = name[len("remp_robot."):]
            if not any(target == a or (target.startswith(a + ".") and a not in BACKEND_BASE) for a in allowed):
                bad.append(f"remp_robot/{path.relative_to(PKG)}:{line} ({layer}) imports {name}")
    return bad


def test_no_module_imports_a_layer_above_its_own():
    assert _breaks() == []


@pytest.mark.parametrize("path, layer, target", [
    ("backends/ur/cell.py", "backends.ur", "remp_robot.backends.sim.cell"),
    ("emulator/arm.py", "emulator", "remp_robot.backends.ur.arm"),
    ("loop/engine.py", "loop", "remp_robot.cli.common"),
    ("procs.py", "procs", "remp_robot.config"),
])
def test_the_layer_check_sees_a_break(tmp_path, monkeypatch, path, layer, target):
    """The checker itself: a module importing one above its layer is reported."""
    fake = tmp_path / "remp_robot" / path
    fake.parent.mkdir(parents=True)
    fake.write_text(f"def f():\n    import {target}\n")
    monkeypatch.setattr(sys.modules[__name__], "PKG", tmp_path / "remp_robot")
    assert _breaks() == [f"remp_robot/{path}:2 ({layer}) imports {target}"]


@pytest.mark.parametrize("modules", [
    ["remp_robot.calibration.board", "remp_robot.calibration.hand_eye", "remp_robot.calibration.poses",
     "remp_robot.calibration.table"],
    ["remp_robot.backends.ur.cell", "remp_robot.backends.cell", "remp_robot.backends.safety"],
])
def test_code_that_needs_no_simulator_loads_no_pybullet(modules):
    code = "import sys\n" + "".join(f"import {m}\n" for m in modules) + "print('pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
