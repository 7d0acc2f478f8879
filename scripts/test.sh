#!/usr/bin/env bash
# Sets everything up and runs all checks: Rust lints and tests, Python lints, types and tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh dev
echo "== cargo fmt"; cargo fmt --all -- --check
echo "== cargo clippy"; cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo test"; cargo test --workspace --quiet
echo "== ruff"; .venv/bin/ruff check python tests; .venv/bin/ruff format --check python tests
echo "== mypy"; .venv/bin/mypy
echo "== stubtest"; .venv/bin/python -m mypy.stubtest cimkit._core
echo "== pytest"; .venv/bin/pytest -q
