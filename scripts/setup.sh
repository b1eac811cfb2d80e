#!/usr/bin/env bash
# Installs what hubo-rs needs on a fresh Debian machine with Rust. Safe to run again.
#
#   scripts/setup.sh          # everything the tests need (scripts/test.sh runs this)
#   scripts/setup.sh --build  # only what building hubo-rs needs (scripts/demo.sh runs this)
#   scripts/setup.sh --viewer # that, and the Rerun viewer for hubo viz (scripts/viz.sh runs this)
#   scripts/setup.sh --python # that, and what the Python package needs (scripts/python.sh runs this)
#
# To build: a C compiler, libclang (qhull's bindings, for the stability crate's hull methods) and
# the mold linker (.cargo/config.toml: links the test binaries several times faster than ld).
# The viewer: the PyPI wheel rerun-sdk (it carries Rerun's native and web viewer) in a venv,
# .venv/ in this checkout, where `hubo viz` finds it. Its version must match the SDK hubo is built
# with (tools/Cargo.toml). The Python package `hubo` (python/, built by scripts/python.sh): maturin
# (PyO3's builder), numpy and pytest from PyPI in the same venv. To test, also: Debian's chromium
# and the PyPI package playwright (the screenshot test opens the web viewer in headless
# Chromium), urdfdom's check_urdf (our URDF through the standard parser), rsvg-convert
# (hubo view --out x.png), can-utils, cyclictest (hubo jitter --vs-cyclictest), systemd-analyze
# (the units' checks; systemd need not run), GNU parallel (the climbing sweep's command line for
# other machines, run here on this one), QEMU with a Debian kernel and a static busybox when
# this kernel has no vcan (the CAN tests then run in a guest, tests/vcan/run.sh), cargo-nextest,
# and cargo-fuzz with nightly Rust (scripts/fuzz.sh).
set -euo pipefail
viewer=0
python=0
case "${1:-}" in
  "") all=1; viewer=1; python=1 ;;
  --build) all=0 ;;
  --viewer) all=0; viewer=1 ;;
  --python) all=0; python=1 ;;
  -h|--help) sed -n '2,21s/^# \{0,1\}//p' "$0"; exit 0 ;;
  *) echo "setup.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
esac
need_apt=()
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)
ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || need_apt+=(libclang-dev)
command -v mold >/dev/null 2>&1 || need_apt+=(mold)
if [ "$all" = 1 ]; then
  command -v check_urdf >/dev/null 2>&1 || need_apt+=(liburdfdom-tools)
  command -v rsvg-convert >/dev/null 2>&1 || need_apt+=(librsvg2-bin)
  command -v candump >/dev/null 2>&1 || need_apt+=(can-utils)
  command -v cyclictest >/dev/null 2>&1 || need_apt+=(rt-tests)
  command -v systemd-analyze >/dev/null 2>&1 || need_apt+=(systemd)
  command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
  command -v parallel >/dev/null 2>&1 || need_apt+=(parallel)
  # The remote tests make network namespaces and a veth pair (ip netns, ip link).
  command -v ip >/dev/null 2>&1 || need_apt+=(iproute2)
  # The TLS test of the bridge makes its certificates.
  command -v openssl >/dev/null 2>&1 || need_apt+=(openssl)
  # The CAN tests need the kernel's vcan. Without it here, tests/vcan/run.sh boots Debian's
  # kernel in QEMU instead: install that (and a static busybox for the guest's initramfs).
  if ! { ip link show vcan0 >/dev/null 2>&1 || modinfo vcan >/dev/null 2>&1; }; then
    command -v qemu-system-x86_64 >/dev/null 2>&1 || need_apt+=(qemu-system-x86)
    ls /boot/vmlinuz-* >/dev/null 2>&1 || need_apt+=(linux-image-amd64)
    [ -x /bin/busybox ] || need_apt+=(busybox-static)
    command -v cpio >/dev/null 2>&1 || need_apt+=(cpio)
  fi
fi
if [ "$viewer" = 1 ] || [ "$python" = 1 ]; then
  command -v python3 >/dev/null 2>&1 || need_apt+=(python3)
  python3 -c 'import ensurepip, venv' >/dev/null 2>&1 || need_apt+=(python3-venv)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]} (apt)"
  sudo=()
  [ "$(id -u)" -eq 0 ] || sudo=(sudo)
  "${sudo[@]}" apt-get update -qq
  "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi
# Whether every named PyPI package is in venv $1 (`pip show A B` succeeds when any one is).
all_installed() {
  local venv=$1 name
  shift
  for name in "$@"; do
    "$venv/bin/pip" show -q "$name" >/dev/null 2>&1 || return 1
  done
}
command -v cargo >/dev/null 2>&1 || { echo "setup: cargo not found; install Rust (rustup) first" >&2; exit 2; }
if [ "$viewer" = 1 ]; then
  rerun_version=0.36.3   # = the rerun crate in tools/Cargo.toml
  venv="$(cd "$(dirname "$0")/.." && pwd)/.venv"
  [ -x "$venv/bin/pip" ] || python3 -m venv "$venv"
  want=("rerun-sdk==$rerun_version")
  # The tests also read recordings back (Rerun's dataframe API needs datafusion) and drive Chromium.
  [ "$all" = 1 ] && want=("rerun-sdk[datafusion]==$rerun_version" "playwright==1.66.0")
  names=("${want[@]%%==*}"); names=("${names[@]%%\[*}")
  [ "$all" = 1 ] && names+=(datafusion)
  if ! all_installed "$venv" "${names[@]}" \
      || [ "$("$venv/bin/rerun" --version 2>/dev/null | awk '{print $2}')" != "$rerun_version" ]; then
    echo "setup: installing ${want[*]} into $venv (pip)"
    "$venv/bin/pip" install -q --disable-pip-version-check "${want[@]}"
  fi
  # The viewer asks nobody over the network here.
  "$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
fi
if [ "$python" = 1 ]; then
  venv="$(cd "$(dirname "$0")/.." && pwd)/.venv"
  [ -x "$venv/bin/pip" ] || python3 -m venv "$venv"
  want=("maturin==1.16.0" "numpy>=1.21" "pytest>=7")
  if ! all_installed "$venv" maturin numpy pytest; then
    echo "setup: installing ${want[*]} into $venv (pip)"
    "$venv/bin/pip" install -q --disable-pip-version-check "${want[@]}"
  fi
fi
[ "$all" = 1 ] || exit 0
if ! cargo nextest --version >/dev/null 2>&1; then
  echo "setup: installing cargo-nextest"
  cargo install cargo-nextest --locked
fi
# The fuzz targets (scripts/fuzz.sh): cargo-fuzz, and nightly Rust for libFuzzer's sanitizers.
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "setup: installing cargo-fuzz"
  cargo install cargo-fuzz --locked
fi
if command -v rustup >/dev/null 2>&1 && ! rustup toolchain list | grep -q '^nightly'; then
  echo "setup: installing the nightly toolchain (for cargo fuzz)"
  rustup toolchain install nightly --profile minimal || echo "setup: no nightly; scripts/fuzz.sh falls back to stable without ASan" >&2
fi
