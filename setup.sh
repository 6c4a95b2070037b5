#!/usr/bin/env bash
# Installs remp-robot and its test tools into ./.venv (Python 3.11; pybullet has no newer wheel).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
# open3d (perception's table fit) needs Debian's libusb at import time.
if ! ldconfig -p 2>/dev/null | grep -q "libusb-1.0.so.0"; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null; }
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
# Ray (pinned in pyproject.toml) brings the `ray` command for cluster sweeps: `ray start --head` on
# the head, `ray start --address HEAD:6379` on each worker node (the same ./setup.sh there).
.venv/bin/ray --version >/dev/null
echo "installed: $(.venv/bin/remp-robot --version 2>/dev/null || echo remp-robot)" >&2
