#!/usr/bin/env bash
# Creates .venv (if missing) and installs SoilDoze into it from this checkout, non-editable,
# with the test tools. Sourced by run.sh and test.sh; safe to run again.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# Build tools first, so the package's own build finds them.
.venv/bin/python -m pip install --quiet "maturin>=1.7,<2"
# Non-editable: the tests run against the installed wheel, as a user's install would.
.venv/bin/python -m pip install --quiet --no-build-isolation ".[test]"
