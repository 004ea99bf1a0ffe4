#!/usr/bin/env bash
# Create .venv and install NavOL with the extras named in $1 (default: test).
# torch is pinned (torch==2.13.0, CPU build) in pyproject.toml: a looser range pulls a CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS="${1:-test}"
PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet -e ".[${EXTRAS}]"
