#!/usr/bin/env bash
# Sets up, builds, starts hubod with the kinematic backend, and moves the arms with `hubo demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --build   # a C compiler, libclang, mold: nothing the demo does not need
echo "demo: building hubod and hubo (release) ..."
cargo build --release -q -p hubod -p hubo-tools
instance="demo$$"
./target/release/hubod --instance "$instance" &
daemon=$!
trap 'kill -TERM $daemon 2>/dev/null; wait $daemon 2>/dev/null || true' EXIT
for _ in $(seq 50); do ./target/release/hubo --instance "$instance" read >/dev/null 2>&1 && break; sleep 0.1; done
./target/release/hubo --instance "$instance" demo
./target/release/hubo --instance "$instance" pose REB=-1.0 LEB=-1.0 --wait
./target/release/hubo --instance "$instance" read
