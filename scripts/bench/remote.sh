#!/usr/bin/env bash
# The latency of hubod's state through hubo-bridge (Zenoh over TCP on loopback) beside the same
# states read locally through iceoryx2, in one run: hubod (kinematic robot, real time), a bridge
# with a throw-away user, and `hubo --remote ... bench remote`. Release build.
#
#   bash scripts/bench/remote.sh [--samples N] [--state-every N] [--json]
set -euo pipefail
cd "$(dirname "$0")/../.."
samples=3000
every=1
json=()
while [ $# -gt 0 ]; do
  case "$1" in
    --samples) samples=${2:?--samples N}; shift 2 ;;
    --state-every) every=${2:?--state-every N}; shift 2 ;;
    --json) json=(--json); shift ;;
    -h|--help) sed -n '2,6s/^# \{0,1\}//p' "$0"; exit 0 ;;
    *) echo "remote.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
bin=target/release
for b in hubod hubo hubo-bridge; do
  [ -x "$bin/$b" ] || { echo "remote.sh: $bin/$b missing: cargo build --release -p hubod -p hubo-tools -p hubo-remote" >&2; exit 1; }
done
dir=$(mktemp -d)
inst="rb$$"
port=$((20000 + $$ % 20000))
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$dir"; }
pids=()
trap cleanup EXIT
echo "bench:$(head -c 12 /dev/urandom | base64)" > "$dir/users"
cut -d: -f2- "$dir/users" > "$dir/password"
chmod 600 "$dir/users"
"$bin/hubod" --instance "$inst" 2>"$dir/hubod.log" &
pids+=($!)
"$bin/hubo-bridge" --instance "$inst" --listen "tcp/127.0.0.1:$port" --users "$dir/users" --state-every "$every" 2>"$dir/bridge.log" &
pids+=($!)
sleep 2
"$bin/hubo" --instance "$inst" --remote "tcp/127.0.0.1:$port" --user bench --password-file "$dir/password" \
  bench remote --samples "$samples" "${json[@]}"
