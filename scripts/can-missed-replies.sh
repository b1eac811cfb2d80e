#!/usr/bin/env bash
# Missed replies per cycle of the can backend against hubo-vboards, at four loop periods with the
# reply timeout at half the period (debug build). Needs vcan: run it through the harness,
#   bash tests/vcan/run.sh bash scripts/can-missed-replies.sh
set -euo pipefail
cd "$(dirname "$0")/.."
B=target/debug
cfg=${TMPDIR:-/tmp}/can-missed.toml
for pt in "0.01 0.005" "0.02 0.01" "0.04 0.02" "0.1 0.05"; do
  set -- $pt
  printf 'period_s = %s\n[can]\nreply_timeout_s = %s\nfault_after_cycles = 10\n' "$1" "$2" > "$cfg"
  $B/hubo-vboards --bus vcan0,vcan1 2>/dev/null & vb=$!
  sleep 0.3
  $B/hubod --instance canmiss --backend can --bus vcan0,vcan1 --no-rt --config "$cfg" 2>/dev/null & hd=$!
  sleep 2
  a=$($B/hubo --instance canmiss read --json); sleep 8; b=$($B/hubo --instance canmiss read --json)
  kill $hd; wait $hd || true; kill $vb; wait $vb 2>/dev/null || true
  python3 - "$a" "$b" "$1" "$2" <<'PY'
import json, sys
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
dc = b["seq"] - a["seq"]; dt = (b["stamp_ns"] - a["stamp_ns"]) * 1e-9
m = b["bus"]["missed_replies"] - a["bus"]["missed_replies"]
print(f"period {sys.argv[3]} s, timeout {sys.argv[4]} s: {dc/dt:.1f} Hz, {m/dc:.2f} missed replies per cycle, {b['timing']['overruns']-a['timing']['overruns']} overruns")
PY
done
