#!/usr/bin/env bash
# Stability benchmarks (BENCHMARKS.md §6): time per check of every method on the shipped stances,
# then the CPU share of hubo-stability beside hubod (simulator, 100 Hz) for the default methods
# and for all of them. Arguments: [SECONDS] [--json].
set -euo pipefail
cd "$(dirname "$0")/.."
secs=10; json=0
for a in "$@"; do case "$a" in --json) json=1 ;; -h|--help) sed -n '2,4p' "$0"; exit 0 ;; *) secs=$a ;; esac; done
cargo build --release -q -p hubod -p hubo-stability -p hubo-tools --bins
cargo build --release -q -p hubo-stability --example bench_methods
B=target/release
if [ $json = 1 ]; then $B/examples/bench_methods --json 2>/dev/null; else $B/examples/bench_methods; fi

ticks() { awk '{print $14 + $15}' /proc/$1/stat; }   # utime + stime, clock ticks
hz=$(getconf CLK_TCK)
inst=benchstab$$
$B/hubod --instance $inst --backend sim 2>/dev/null & hubod=$!
trap 'kill $hubod 2>/dev/null || true' EXIT
sleep 3
for methods in exact,zmp exact,linear,minkowski,zmp; do
  $B/hubo-stability --instance $inst --methods $methods 2>/dev/null & st=$!
  sleep 2
  s0=$(ticks $st); d0=$(ticks $hubod); t0=$(date +%s.%N)
  r0=$($B/hubo --instance $inst stability --json)
  sleep "$secs"
  s1=$(ticks $st); d1=$(ticks $hubod); t1=$(date +%s.%N)
  r1=$($B/hubo --instance $inst stability --json)
  kill $st; wait $st 2>/dev/null || true
  python3 - "$methods" "$s0" "$s1" "$d0" "$d1" "$t0" "$t1" "$hz" "$r0" "$r1" "$json" <<'PY'
import json, sys
m, s0, s1, d0, d1, t0, t1, hz, r0, r1, js = sys.argv[1:]
wall = float(t1) - float(t0); hz = float(hz)
a, b = json.loads(r0), json.loads(r1)
states = b["state_seq"] - a["state_seq"]; results = b["seq"] - a["seq"]; skipped = b["skipped"] - a["skipped"]
out = {"methods": m, "seconds": round(wall, 1), "stability_cpu_percent": round((int(s1) - int(s0)) / hz / wall * 100, 1),
       "hubod_cpu_percent": round((int(d1) - int(d0)) / hz / wall * 100, 1), "states": states, "results": results, "skipped": skipped}
print(json.dumps(out) if js == "1" else
      f"hubo-stability --methods {m}: {out['stability_cpu_percent']} % of a core (hubod {out['hubod_cpu_percent']} %), "
      f"{results} results for {states} states in {out['seconds']} s, {skipped} skipped")
PY
done
