#!/usr/bin/env bash
# Set up (venv + pinned requirements, bpy included) and run the main job on the embedded
# default scene: writes EXRs, PNG previews and report.json to ./out (or $1).
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/setup_venv.sh
exec "$VENV/bin/python" examples/default_scene.py --out "${1:-out}"
