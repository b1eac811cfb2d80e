#!/usr/bin/env bash
# Sets up and runs every test (CI runs this, through .ci/run), cheapest check first:
#   1. format and lints (cargo fmt --check, cargo clippy -D warnings): a bad commit fails here;
#      from here on the fuzz targets build in the background at idle priority;
#   2. one build of every target (binaries, tests, examples: one feature set, nothing built twice);
#   3. the web viewer's test alone, the fuzz build paused meanwhile: Rerun's viewer in headless
#      Chromium renders in software, and beside the CAN guest's emulated CPU or the fuzz build it
#      fell minutes behind the stream (about 1 min alone);
#   4. the Python package's wheel (scripts/python.sh, into .venv/);
#   5. the CAN tests in the vcan guest (tests/vcan/run.sh) in the background, beside the doc
#      tests, nextest (unit tests and the end-to-end tests that start real hubod / hubo
#      processes over real iceoryx2 shared memory) and pytest (python/tests: the package
#      against real hubod processes);
#   6. every fuzz target for 20 s from its seeds, two at a time.
# Each stage's start is printed with the time so far: the README's breakdown comes from it.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
stage() { printf '\ntest.sh: %s  [%d s]\n' "$*" $((SECONDS - start)); }

bash scripts/setup.sh
# PyO3's build script asks this interpreter, here and in scripts/python.sh: one build of it.
export PYO3_PYTHON="$PWD/.venv/bin/python"

stage "format and lints"
cargo fmt --all --check
(cd fuzz && cargo fmt --check)
logs=$(mktemp -d)
# The fuzz targets build from here on at idle priority: they take only what the main build and
# the tests leave of the CPU (the serial tail of the build, the tests' waiting). In a process
# group of their own (job control, `set -m`), to be paused and ended as one; not in a session of
# their own (setsid): the kernel's autogroups would then share the CPU half and half, nice or not.
set -m
nice -n 19 bash scripts/fuzz.sh --build-only >"$logs/fuzz-build" 2>&1 &
fuzz_build=$!
set +m
# On any exit, nothing of ours keeps running in the background. Every command here must succeed
# (`|| true`): under `set -e` a failing one (the group already gone) would make a passing run exit 1.
trap 'kill -CONT -- -$fuzz_build 2>/dev/null || true; kill -- -$fuzz_build $(jobs -p) 2>/dev/null || true; rm -rf "$logs"' EXIT
cargo clippy --workspace --all-targets --locked -- -D warnings

stage "build"
cargo build --workspace --all-targets --locked
# The CAN test binary's path, from the build just made (`--workspace`, as above: a `-p` here
# would resolve other features and rebuild the dependencies).
vcan_tests=$(cargo test --workspace --no-run --locked --message-format=json 2>/dev/null |
  grep '"kind":\["test"\].*"name":"vcan"' | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -1)
[ -x "$vcan_tests" ] || { echo "test.sh: could not find the vcan test binary" >&2; exit 1; }

failed=()
web_viewer='binary(viz) & test(the_web_viewer)'
stage "the web viewer's test, alone"
kill -STOP -- -"$fuzz_build" 2>/dev/null || true
cargo nextest run --workspace --locked -E "$web_viewer" || failed+=("web viewer test")
kill -CONT -- -"$fuzz_build" 2>/dev/null || true

stage "the Python package"
bash scripts/python.sh --no-setup

stage "CAN tests in the guest beside doc tests, nextest and pytest"
bash tests/vcan/run.sh "$vcan_tests" --test-threads=1 >"$logs/vcan" 2>&1 &
vcan=$!
cargo test --doc --workspace --locked || failed+=("doc tests")
cargo nextest run --workspace --locked --no-fail-fast -E "not binary(vcan) & not ($web_viewer)" ||
  failed+=(nextest)
.venv/bin/pytest -q -p no:cacheprovider python/tests || failed+=(pytest)
stage "waiting for the CAN tests"
wait "$vcan" || failed+=("CAN tests")
cat "$logs/vcan"
stage "waiting for the fuzz build"
wait "$fuzz_build" || { cat "$logs/fuzz-build"; failed+=("fuzz build"); }
if [ ${#failed[@]} -gt 0 ]; then
  echo "test.sh: failed: ${failed[*]}" >&2
  exit 1
fi

stage "fuzz targets, 20 s each, one per core"
bash scripts/fuzz.sh --time 20 can_decode trajectory_file >"$logs/fuzz-1" 2>&1 &
fuzz_1=$!
bash scripts/fuzz.sh --time 20 config_files wire_frames || failed+=(fuzz)
wait "$fuzz_1" || failed+=(fuzz)
cat "$logs/fuzz-1"
if [ ${#failed[@]} -gt 0 ]; then
  echo "test.sh: failed: ${failed[*]}" >&2
  exit 1
fi
stage "done"
