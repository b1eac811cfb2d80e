#!/usr/bin/env bash
# Sets up and runs every test: unit tests, doc tests, and the end-to-end tests that start real
# hubod / hubo processes talking over real iceoryx2 shared memory.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# The end-to-end tests run the workspace's binaries: build them first.
cargo build --workspace --bins --locked
cargo test --doc --workspace --locked
cargo nextest run --workspace --locked --no-fail-fast
