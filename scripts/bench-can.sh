#!/usr/bin/env bash
# Bus load of the can backend for both CAN tables (BENCHMARKS.md §5): frames per cycle and load at
# 1 Mbit/s at 100 and 200 Hz, from the frames actually sent, against hubo-vboards on real vcan
# (natively, or in a QEMU guest: tests/vcan/run.sh). Arguments: [CYCLES] [--json].
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p hubo-tools --bin hubo-vboards
cargo build --release -q -p hubo-drivers --example can_load
exec bash tests/vcan/run.sh bash -c '
  set -e
  for table in drchubo huboplus; do
    target/release/hubo-vboards --table $table --bus vcan0,vcan1 2>/dev/null & boards=$!
    sleep 0.5
    target/release/examples/can_load $table "$@"
    kill $boards; wait $boards 2>/dev/null || true
  done' can_load "$@"
