#!/usr/bin/env bash
# Set up and run every test: the full suite with real Blender (bpy 5.0.1, numpy<2), then the
# core suite again without bpy on numpy 2 (the add-on tests must skip there, with a reason).
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/setup_venv.sh
"$VENV/bin/python" -m pytest "$@"
VENV=.venv-core REQS=requirements-core.txt source tools/setup_venv.sh
.venv-core/bin/python -m pytest -q "$@"
