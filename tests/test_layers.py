"""The import layers (docs/design.md), read from the source with ast, lazy imports included.

    model <- geometry <- planning, perception
    backends (interfaces, commands, safety, dry run, cell registry) <- backends/sim, backends/ur
    execution <- loop <- session, bench <- cli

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
BASE = {"errors", "config", "model"}

# layer -> the remp_robot modules (prefixes) it may import besides itself
ALLOWED: dict[str, set[str]] = {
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
            continue  # cli, the top-level package and version helpers may import anything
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


def test_the_layer_check_sees_a_break(tmp_path, monkeypatch):
    """The checker itself: a backend importing the executor is reported."""
    fake = tmp_path / "remp_robot"
    (fake / "backends" / "ur").mkdir(parents=True)
    (fake / "backends" / "ur" / "cell.py").write_text("def f():\n    from remp_robot.backends.sim.cell import SimCell\n")
    monkeypatch.setattr(sys.modules[__name__], "PKG", fake)
    assert _breaks() == ["remp_robot/backends/ur/cell.py:2 (backends.ur) imports remp_robot.backends.sim.cell"]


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
