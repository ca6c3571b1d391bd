#!/usr/bin/env bash
# Creates (idempotently) the Python environment the outside-tool checks use: the `nnf`
# package (decomposability and min-cost of our c2d exports). Usage: setup.sh [VENV_DIR]
set -euo pipefail
venv="${1:-$(cd "$(dirname "$0")/../.." && pwd)/target/pyenv}"
python=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check nnf==0.4.1
echo "$venv"
