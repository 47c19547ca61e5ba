# Source me: creates (once) and activates a venv with the pinned requirements.
#   VENV (default .venv) and REQS (default requirements.txt) choose which.
set -euo pipefail
VENV="${VENV:-.venv}"
REQS="${REQS:-requirements.txt}"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip
fi
stamp="$VENV/.installed-$(sha1sum "$REQS" | cut -c1-12)"
if [ ! -f "$stamp" ]; then
  "$VENV/bin/python" -m pip install -q -r "$REQS"
  touch "$stamp"
fi
