#!/usr/bin/env bash
# Simulator speed beside MuJoCo (see scripts/bench/sim_rtf.py). Installs MuJoCo from PyPI into
# target/bench-venv the first time. Arguments go to sim_rtf.py (--seconds S, --json, --only NAME).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p hubod -p hubo-tools
cargo build --release -q -p hubo-model --example scene_json
venv=target/bench-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import mujoco" 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q mujoco
fi
exec python3 scripts/bench/sim_rtf.py --python "$venv/bin/python" "$@"
