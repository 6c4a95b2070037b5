#!/usr/bin/env bash
# Installs remp-robot and its test tools into ./.venv (Python 3.11; pybullet has no newer wheel).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
echo "installed: $(.venv/bin/remp-robot --version 2>/dev/null || echo remp-robot)" >&2
