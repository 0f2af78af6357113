#!/usr/bin/env bash
# Sets up the environment and runs the main job (for now: the soil-model demo).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
.venv/bin/python -m soildoze.demo
