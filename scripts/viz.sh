#!/usr/bin/env bash
# Sets up the viewer, builds, and starts the simulated robot in a scene with the stability process
# and the live 3-D view in the browser; prints the address to open. Ctrl-C stops everything.
#
#   scripts/viz.sh [SCENE.toml]   # default: sim-backend/scenes/ladder-on-rung.toml
#
# Then, from another terminal: ./target/release/hubo --instance viz demo   (moves the arms)
set -euo pipefail
case "${1:-}" in
  -h|--help) sed -n '2,8s/^# \{0,1\}//p' "$0"; exit 0 ;;
esac
cd "$(dirname "$0")/.."
scene="${1:-sim-backend/scenes/ladder-on-rung.toml}"
[ -f "$scene" ] || { echo "viz.sh: no scene file '$scene'" >&2; exit 2; }
bash scripts/setup.sh --viewer   # the build's packages, and the Rerun viewer into .venv
echo "viz: building hubod, hubo-stability and hubo (release) ..."
cargo build --release -q -p hubod -p hubo-stability -p hubo-tools
bin="${CARGO_TARGET_DIR:-target}/release"
"$bin/hubod" --instance viz --backend sim --scene "$scene" &
pids=($!)
trap 'kill -TERM "${pids[@]}" 2>/dev/null; wait 2>/dev/null || true' EXIT
for _ in $(seq 100); do "$bin/hubo" --instance viz read >/dev/null 2>&1 && break; sleep 0.1; done
"$bin/hubo-stability" --instance viz &
pids+=($!)
"$bin/hubo" --instance viz viz --web
