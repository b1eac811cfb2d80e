#!/usr/bin/env bash
# Sets up the viewer, builds, and starts the simulated robot in a scene with the stability process
# and the live 3-D view in the browser; prints the address to open. Ctrl-C stops everything.
#
#   scripts/viz.sh [SCENE.toml | floor]   # default: sim-backend/scenes/ladder-on-rung.toml
#
# Then, from another terminal: ./target/release/hubo --instance viz demo   (moves the arms;
# on the ladder the robot lets go and falls, on the floor it stands)
set -euo pipefail
case "${1:-}" in
  -h|--help) sed -n '2,8s/^# \{0,1\}//p' "$0"; exit 0 ;;
esac
cd "$(dirname "$0")/.."
scene="${1:-sim-backend/scenes/ladder-on-rung.toml}"
scene_args=(--scene "$scene")
if [ "$scene" = floor ]; then
  scene_args=() # hubod's default scene: a flat floor
elif [ ! -f "$scene" ]; then
  echo "viz.sh: no scene file '$scene' (give a scene's TOML file, or 'floor')" >&2
  exit 2
fi
bash scripts/setup.sh --viewer   # the build's packages, and the Rerun viewer into .venv
echo "viz: building hubod, hubo-stability and hubo (release) ..."
cargo build --release -q -p hubod -p hubo-stability -p hubo-tools
bin="${CARGO_TARGET_DIR:-target}/release"
"$bin/hubod" --instance viz --backend sim "${scene_args[@]}" &
pids=($!)
trap 'kill -TERM "${pids[@]}" 2>/dev/null; wait 2>/dev/null || true' EXIT
for _ in $(seq 100); do "$bin/hubo" --instance viz read >/dev/null 2>&1 && break; sleep 0.1; done
"$bin/hubo-stability" --instance viz &
pids+=($!)
"$bin/hubo" --instance viz viz --web
