#!/usr/bin/env bash
# Creates (idempotently) the Python environment of the outside-tool checks: the `nnf`
# package (decomposability and min-cost of our c2d exports) and `eclipse-zenoh` (the
# Python client, agent/python/uplan_client.py, against real runs). Usage: setup.sh [VENV_DIR]
set -euo pipefail
venv="${1:-$(cd "$(dirname "$0")/../.." && pwd)/target/pyenv}"
python=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check nnf==0.4.1 eclipse-zenoh==1.10.2
echo "$venv"
