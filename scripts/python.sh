#!/usr/bin/env bash
# Builds the Python package `hubo` (python/: PyO3 + maturin) as a wheel for this machine's Python
# and installs it into .venv/ of this checkout, with numpy. The wheel stays in target/wheels/:
# `pip install target/wheels/hubo-*.whl` puts it into any other environment of the same Python.
#
#   scripts/python.sh            # debug build (what the tests use; quick to build)
#   scripts/python.sh --release  # optimised
#   scripts/python.sh --no-setup # skip scripts/setup.sh --python (scripts/test.sh ran it already)
#
# Then: .venv/bin/python -c "import hubo; print(hubo.connect().state())" with hubod running.
set -euo pipefail
cd "$(dirname "$0")/.."
release=()
setup=1
for a in "$@"; do
  case "$a" in
    --release) release=(--release) ;;
    --no-setup) setup=0 ;;
    -h|--help) sed -n '2,11s/^# \{0,1\}//p' "$0"; exit 0 ;;
    *) echo "python.sh: unknown option '$a' (see --help)" >&2; exit 2 ;;
  esac
done
[ "$setup" = 1 ] && bash scripts/setup.sh --python
venv="$PWD/.venv"
# The venv's interpreter for PyO3's build script, as in scripts/test.sh's cargo build (the same
# value there and here: the build is reused, not redone).
export PYO3_PYTHON="$venv/bin/python"
rm -f target/wheels/hubo-*.whl
"$venv/bin/maturin" build --quiet -m python/Cargo.toml "${release[@]}" --out target/wheels
wheel=$(ls target/wheels/hubo-*.whl)
"$venv/bin/pip" install -q --disable-pip-version-check --force-reinstall --no-deps "$wheel"
# From outside the source tree: the installed package, not python/hubo/.
(cd / && "$venv/bin/python" -c 'import hubo, numpy; hubo.JOINT_NAMES')
echo "python.sh: installed $wheel into $venv"
