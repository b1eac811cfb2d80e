#!/usr/bin/env bash
# Runs hubo-rs's fuzz targets (fuzz/, cargo fuzz + libFuzzer) for a bounded time each.
#
#   scripts/fuzz.sh                      # every target, 20 s each (what CI runs)
#   scripts/fuzz.sh --time 600 wire_frames
#   scripts/fuzz.sh --json               # one JSON summary line per target on stdout
#   scripts/fuzz.sh --build-only         # build the targets, run nothing (scripts/test.sh)
#
# Each target starts from its committed seeds (fuzz/seeds/TARGET: example files, and every input
# that once crashed it — so old crashes are re-run as regressions) plus the working corpus in
# fuzz/corpus/TARGET (not committed). A crash stops the run: libFuzzer saves the input under
# fuzz/artifacts/TARGET/; reproduce with `cargo +nightly fuzz run TARGET FILE` from fuzz/, fix it,
# and copy the file into fuzz/seeds/TARGET/ (and add a unit test where the bug was).
set -euo pipefail
self=$(realpath "$0")
cd "$(dirname "$self")/../fuzz"

usage() { sed -n '2,13s/^# \{0,1\}//p' "$self"; }
secs=20 json=0 build_only=0 targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --time) secs="${2:?--time needs seconds}"; shift 2 ;;
    --json) json=1; shift ;;
    --build-only) build_only=1; shift ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "fuzz.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
[[ "$secs" =~ ^[0-9]+$ ]] && [ "$secs" -ge 1 ] || { echo "fuzz.sh: --time $secs: give whole seconds, at least 1" >&2; exit 2; }
all=(can_decode trajectory_file config_files wire_frames)
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")
for t in "${targets[@]}"; do
  [[ " ${all[*]} " == *" $t "* ]] || { echo "fuzz.sh: unknown target '$t' (targets: ${all[*]})" >&2; exit 2; }
done

command -v cargo-fuzz >/dev/null 2>&1 || { echo "fuzz.sh: cargo-fuzz is missing: run scripts/setup.sh" >&2; exit 2; }
# cargo fuzz needs nightly's sanitizer flags; stable can stand in (RUSTC_BOOTSTRAP) without ASan.
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
  fuzz=(cargo +nightly fuzz) sanitizer=address
else
  export RUSTC_BOOTSTRAP=1
  fuzz=(cargo fuzz) sanitizer=none
fi
log() { [ "$json" = 1 ] && echo "$@" >&2 || echo "$@"; }

log "fuzz: building ${#targets[@]} target(s) (sanitizer: $sanitizer)"
blog=$(mktemp)
"${fuzz[@]}" build -s "$sanitizer" >"$blog" 2>&1 || { cat "$blog" >&2; exit 1; }
rm -f "$blog"
[ "$build_only" = 0 ] || exit 0

failed=0
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "seeds/$t"
  out=$(mktemp)
  log "fuzz: $t for $secs s"
  set +e
  "${fuzz[@]}" run -s "$sanitizer" "$t" "corpus/$t" "seeds/$t" -- \
    -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1 >"$out" 2>&1
  rc=$?
  set -e
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$out" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$out" | tail -1 | cut -d' ' -f2)
  if [ $rc -ne 0 ]; then
    failed=1
    grep -E -A1 'panicked|SUMMARY|Test unit written' "$out" >&2 || tail -30 "$out" >&2
  fi
  log "fuzz: $t: ${runs:-0} inputs, coverage ${cov:-0}, $( [ $rc -eq 0 ] && echo 'no crash' || echo "CRASHED (exit $rc)")"
  [ "$json" = 1 ] && printf '{"target":"%s","seconds":%s,"inputs":%s,"coverage":%s,"crashed":%s}\n' \
    "$t" "$secs" "${runs:-0}" "${cov:-0}" "$( [ $rc -eq 0 ] && echo false || echo true)"
  rm -f "$out"
done
exit $failed
