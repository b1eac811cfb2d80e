#!/usr/bin/env bash
# Installs what hubo-rs needs on a fresh Debian machine with Rust: a C compiler, urdfdom's
# check_urdf (the tests check our URDF with the standard parser), rsvg-convert (hubo view --out
# x.png), can-utils, QEMU and a Debian kernel when this kernel has no vcan (the CAN tests run in
# a guest then, tests/vcan/run.sh), libclang (qhull's bindings, for the stability crate's hull
# methods), cyclictest (hubo jitter --vs-cyclictest), systemd-analyze (the units' checks; systemd
# need not run), cargo-nextest, and cargo-fuzz with nightly Rust (scripts/fuzz.sh). Safe to run again.
set -euo pipefail
need_apt=()
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)
command -v check_urdf >/dev/null 2>&1 || need_apt+=(liburdfdom-tools)
command -v rsvg-convert >/dev/null 2>&1 || need_apt+=(librsvg2-bin)
command -v candump >/dev/null 2>&1 || need_apt+=(can-utils)
command -v cyclictest >/dev/null 2>&1 || need_apt+=(rt-tests)
command -v systemd-analyze >/dev/null 2>&1 || need_apt+=(systemd)
ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || need_apt+=(libclang-dev)
# The CAN tests need the kernel's vcan. Without it here, tests/vcan/run.sh boots Debian's kernel
# in QEMU instead: install that (and a static busybox for the guest's initramfs).
if ! { ip link show vcan0 >/dev/null 2>&1 || modinfo vcan >/dev/null 2>&1; }; then
  command -v qemu-system-x86_64 >/dev/null 2>&1 || need_apt+=(qemu-system-x86)
  ls /boot/vmlinuz-* >/dev/null 2>&1 || need_apt+=(linux-image-amd64)
  [ -x /bin/busybox ] || need_apt+=(busybox-static)
  command -v cpio >/dev/null 2>&1 || need_apt+=(cpio)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]} (apt)"
  if [ "$(id -u)" -eq 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
  else sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_apt[@]}"; fi
fi
command -v cargo >/dev/null 2>&1 || { echo "setup: cargo not found; install Rust (rustup) first" >&2; exit 2; }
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
