#!/usr/bin/env bash
# Sets up and runs every test: unit tests, doc tests, the end-to-end tests that start real
# hubod / hubo processes talking over real iceoryx2 shared memory, and the CAN tests on the
# kernel's vcan (natively, or in a QEMU guest: tests/vcan/run.sh), then the fuzz targets for 20 s each.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# The end-to-end tests run the workspace's binaries: build them first.
cargo build --workspace --bins --locked
cargo test --doc --workspace --locked
# CAN tests: one test binary, run where vcan0/vcan1 exist.
vcan_tests=$(cargo test -p hubo-tests --test vcan --no-run --locked --message-format=json 2>/dev/null |
  grep '"kind":\["test"\].*"name":"vcan"' | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -1)
[ -x "$vcan_tests" ] || { echo "test.sh: could not build the vcan test binary" >&2; exit 1; }
bash tests/vcan/run.sh "$vcan_tests" --test-threads=1
cargo nextest run --workspace --locked --no-fail-fast -E 'not binary(vcan)'
# Every fuzz target, 20 s each from its seeds (which hold every input that once crashed it).
bash scripts/fuzz.sh --time 20
