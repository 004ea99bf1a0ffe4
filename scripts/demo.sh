#!/usr/bin/env bash
# Set up (if needed) and run the main job on the embedded default (procedural scenes, CPU).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh all
exec .venv/bin/navol demo --out "${1:-runs/demo}"
