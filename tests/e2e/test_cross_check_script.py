"""Smoke test of tools/cross_check.py with a stub outside checker (no ../shared needed)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
from tests.conftest import DATA
SCRIPT = ROOT / "tools" / "cross_check.py"

STUB = """import json, sys
plan = json.load(open(sys.argv[2]))
reached = plan.get("x-stub-reached", True)
print(json.dumps({"valid": True, "reached_goal": reached, "errors": []}))
sys.exit(0 if reached else 1)
"""


def test_cross_check_reports_agreement_and_disagreement(tmp_path):
    stub = tmp_path / "stub_checker.py"
    stub.write_text(STUB)
    scenes, plans = tmp_path / "scenes", tmp_path / "plans"
    scenes.mkdir()
    plans.mkdir()
    shutil.copy(DATA / "scene-5.1.json", scenes / "scene-5.1.json")
    shutil.copy(DATA / "plan-5.1.json", plans / "plan-5.1.json")  # both say valid, reached
    doc = json.loads((DATA / "plan-5.1.json").read_text())
    doc["x-stub-reached"] = False  # the stub disagrees on reached_goal
    (plans / "stub-disagrees.json").write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, str(SCRIPT), "--checker", str(stub), "--json", str(scenes), str(plans)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    out = json.loads(r.stdout)
    assert out["pairs"] == 2 and out["agree"] == 1 and out["disagree"] == 1 and out["unpaired"] == []
    status = {Path(row["plan"]).name: row["status"] for row in out["rows"]}
    assert status["plan-5.1.json"] == "agree"
    assert status["stub-disagrees.json"].startswith("DISAGREE: reached_goal")
