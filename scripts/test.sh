#!/usr/bin/env bash
# Sets up the environment and runs every test: Rust (format, lints, unit and property
# tests) and Python (ruff, mypy's stubtest of the native module's stub, pytest against the
# installed wheel). Exits non-zero on any failure.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo test"
cargo test --quiet
echo "== ruff"
.venv/bin/ruff check python tests training
echo "== stubtest"
# The hand-written stub against the installed native module: every name, signature and
# class flag of _core.pyi must match what the binding exports.
.venv/bin/python -m mypy.stubtest soildoze._core
echo "== pytest"
set +e
# -p no:cacheprovider: nothing written into the checkout; tests import the installed package.
.venv/bin/python -m pytest -q -p no:cacheprovider tests
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: the Python suite under tests/ is missing" >&2
  exit 1
fi
exit "$rc"
