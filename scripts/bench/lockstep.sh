#!/usr/bin/env bash
# What an external lock-step client costs hubod, in the same run: N cycles of hubod alone in
# lock-step (it never sleeps) beside N cycles with a Python client it waits for every cycle
# (python/ built by scripts/python.sh). Kinematic and simulated robot. Debug build.
#
#   bash scripts/bench/lockstep.sh [--json]
set -euo pipefail
cd "$(dirname "$0")/../.."
json=0
case "${1:-}" in --json) json=1 ;; -h|--help) sed -n '2,6s/^# \{0,1\}//p' "$0"; exit 0 ;; "") ;; *) echo "lockstep.sh: unknown option '$1'" >&2; exit 2 ;; esac
bin=target/debug
py=.venv/bin/python
rows=()
for backend in kinematic sim; do
  n=$([ "$backend" = sim ] && echo 1000 || echo 10000)
  inst="lsb$$"
  # hubod alone: its run of N cycles, timed from its own state frames (start-up excluded).
  "$bin/hubod" --instance "$inst" --backend "$backend" --no-rt --clock lockstep --lockstep-clients 1 2>/dev/null &
  pid=$!
  sleep 3
  out=$("$py" - "$inst" "$n" <<'PY'
import sys, time, hubo
inst, n = sys.argv[1], int(sys.argv[2])
with hubo.connect(inst).lockstep() as ls:
    s = ls.step()
    t = time.monotonic()
    for _ in range(n):
        s = ls.step()
    client = time.monotonic() - t
# Left: hubod runs on alone, as fast as it can; time N of its cycles from the state frames.
r = hubo.connect(inst)
a = r.next_state(timeout=5)
while True:
    b = r.next_state(timeout=5)
    if b.seq - a.seq >= n:
        break
alone = (b.stamp_ns - a.stamp_ns) * 1e-9 * n / (b.seq - a.seq)
print(f"{client} {alone}")
PY
)
  kill "$pid"; wait "$pid" 2>/dev/null || true
  read -r client alone <<<"$out"
  rows+=("$backend $n $client $alone")
done
for r in "${rows[@]}"; do
  read -r backend n client alone <<<"$r"
  if [ "$json" = 1 ]; then
    printf '{"backend":"%s","cycles":%s,"with_client_s":%.3f,"alone_s":%.3f}\n' "$backend" "$n" "$client" "$alone"
  else
    awk -v b="$backend" -v n="$n" -v c="$client" -v a="$alone" 'BEGIN {
      printf "%-9s %6d cycles: with a Python lock-step client %.2f s (%.0f us/cycle), hubod alone %.2f s (%.0f us/cycle); the client adds %.0f us/cycle\n",
        b, n, c, c / n * 1e6, a, a / n * 1e6, (c - a) / n * 1e6 }'
  fi
done
