#!/usr/bin/env bash
# Sets everything up and runs all checks: Rust format, lints and tests; Python lints, types and
# tests (the package, tests/, benchmarks/, studies/ and scripts/).
#
# Fast on a fresh clone without dropping a check (docs/benchmarks.md has the figures):
# - clippy lints the workspace while `cargo test` builds it (clippy-driver as the workspace's
#   compiler wrapper, as `cargo clippy` runs it, warnings denied): one build of the workspace
#   and its dependencies instead of a check and a build;
# - the Rust checks run beside the Python setup (pip mostly waits on the disk, cargo on the
#   CPU), in target/ while the wheel builds in target/wheel, so neither waits for the other's
#   lock; the Rust vehicle client the Python tests run is the one this build made;
# - pytest runs in two processes, a test file per process.
set -euo pipefail
cd "$(dirname "$0")/.."
started=$SECONDS
say() { echo "== $1 ($((SECONDS - started)) s)"; }
mkdir -p target

# The workspace's lint and test build: the same settings for `cargo test` here and for the
# `cargo build` of the Rust vehicle client inside pytest, so that the second finds it built.
rust_env() {
  RUSTFLAGS="-D warnings" RUSTC_WORKSPACE_WRAPPER="$(rustup which clippy-driver 2>/dev/null || command -v clippy-driver)" "$@"
}

rust_log=target/rust-checks.log
(
  say "cargo fmt"
  cargo fmt --all -- --check
  say "cargo clippy (every target) and the test build"
  rust_env cargo test --workspace --all-targets --no-run --quiet
  say "cargo test"
  rust_env cargo test --workspace --quiet
  say "Rust checks done"
) > "$rust_log" 2>&1 &
rust=$!
trap 'kill "$rust" 2>/dev/null || true' EXIT

# The replay's browser test needs a Chromium: Debian's, installed beside the setup where the
# system allows it (root and apt); elsewhere that test is skipped and says why.
browser_log=target/chromium.log
(
  if ! command -v chromium >/dev/null && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get install -y -q chromium || { apt-get update -q && apt-get install -y -q chromium; }
  fi
) > "$browser_log" 2>&1 &
browser=$!

say "setup"
CARGO_TARGET_DIR=target/wheel scripts/setup.sh dev
py_dirs=(python tests benchmarks studies scripts)
say "ruff"
.venv/bin/ruff check "${py_dirs[@]}"
.venv/bin/ruff format --check "${py_dirs[@]}"
say "mypy"
.venv/bin/mypy
.venv/bin/mypy benchmarks studies scripts
say "stubtest"
.venv/bin/python -m mypy.stubtest cimkit._core

rust_ok=0
wait "$rust" || rust_ok=$?
trap - EXIT
cat "$rust_log"
if [ "$rust_ok" -ne 0 ]; then
  echo "the Rust checks failed (exit $rust_ok): see above"
  exit "$rust_ok"
fi

wait "$browser" || echo "no Chromium installed (the replay's browser test is skipped): see $browser_log"
say "pytest"
rust_env .venv/bin/pytest -q -n 2 --dist loadfile
say "all checks passed"
