#!/usr/bin/env bash
# Fuzzes what the edge service takes off the wire (decode and a site's receive) for SECONDS
# (default 600), seeded with the module's test vectors: crates/cimkit-edge/examples/fuzz_site.rs.
# Not run in CI; a panic prints its input to keep as a regression test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --quiet --release -p cimkit-edge --example fuzz_site -- "${1:-600}" "${2:-11400714819323198485}"
