#!/usr/bin/env bash
# Runs a command with the Linux kernel's real vcan interfaces vcan0 and vcan1 up, and
# HUBO_VCAN=1 set: natively when this kernel can create vcan devices (a robot computer, most
# laptops; needs root), otherwise inside a throw-away QEMU (TCG) guest that boots Debian's kernel
# and runs the command in a chroot of this machine's own filesystem. Fails loudly if neither is
# possible — it never skips. The command's output is shown; its exit status is ours.
#
#   tests/vcan/run.sh [--vm | --native] COMMAND [ARGS...]
#
# Needs (VM): qemu-system-x86, linux-image-amd64, busybox-static (scripts/setup.sh installs
# them). The guest is slow: test protocol behaviour there, never timing.
set -euo pipefail

usage() { sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; }
mode=auto
case "${1:-}" in
  -h|--help) usage; exit 0 ;;
  --vm) mode=vm; shift ;;
  --native) mode=native; shift ;;
esac
[ $# -gt 0 ] || { usage >&2; exit 2; }

root=$(cd "$(dirname "$0")/../.." && pwd)
work="$root/target/vcan-vm"
mkdir -p "$work"

bring_up() { # in whatever kernel we are in
  for n in vcan0 vcan1; do
    ip link show "$n" >/dev/null 2>&1 || ip link add dev "$n" type vcan
    ip link set up "$n"
  done
}

if [ "$mode" != vm ] && [ "$(id -u)" -eq 0 ] && (ip link show vcan0 >/dev/null 2>&1 || ip link add dev vcan0 type vcan 2>/dev/null); then
  echo "vcan: native (this kernel has vcan)" >&2
  bring_up
  HUBO_VCAN=1 "$@"
  exit $?
fi
if [ "$mode" = native ]; then
  echo "vcan: FAILED — this kernel cannot create vcan devices (and --native was asked)" >&2
  exit 1
fi

# ---- the VM ----
fail() { echo "vcan: FAILED — $*" >&2; exit 1; }
command -v qemu-system-x86_64 >/dev/null || fail "no vcan in this kernel and no qemu-system-x86_64 (apt-get install qemu-system-x86 linux-image-amd64 busybox-static, or run scripts/setup.sh)"
kver=$(ls /lib/modules 2>/dev/null | sort -V | tail -1)
[ -n "$kver" ] && [ -f "/boot/vmlinuz-$kver" ] || fail "no Debian kernel in /boot (apt-get install linux-image-amd64)"
busybox=$(command -v busybox || true)
[ -n "$busybox" ] && file -L "$busybox" 2>/dev/null | grep -q static || busybox=/bin/busybox
[ -x "$busybox" ] || fail "no static busybox (apt-get install busybox-static)"

# Initramfs: busybox, the modules for 9p (the host's files) and vcan, and our /init. Rebuilt
# when the kernel or this script changes.
initrd="$work/initrd-$kver-$(md5sum < "$0" | cut -c1-12).gz"
if [ ! -f "$initrd" ]; then
  tree=$(mktemp -d)
  mkdir -p "$tree/bin" "$tree/lib/modules" "$tree/proc" "$tree/sys" "$tree/dev" "$tree/host"
  cp "$busybox" "$tree/bin/busybox"
  for m in virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci 9pnet 9pnet_virtio netfs fscache 9p can can-raw can-dev vcan; do
    path=$(modinfo -k "$kver" -n "$m" 2>/dev/null) || fail "kernel $kver has no module $m"
    case "$path" in
      *.ko) cp "$path" "$tree/lib/modules/$m.ko" ;;
      *.ko.xz) xz -dc "$path" > "$tree/lib/modules/$m.ko" ;;
      *.ko.zst) zstd -qdc "$path" > "$tree/lib/modules/$m.ko" ;;
      *) echo "$m" >> "$tree/lib/modules/builtin" ;; # built into this kernel
    esac
  done
  cat > "$tree/init" <<'INIT'
#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
for m in virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci 9pnet 9pnet_virtio netfs fscache 9p can can-raw can-dev vcan; do
  [ -f /lib/modules/$m.ko ] && insmod /lib/modules/$m.ko
done
# cache=loose: the guest keeps what it read of the host's files, so the test binaries are read
# over 9p once instead of at every exec (`/usr/bin/time target/debug/hubod --help` run through
# this script: 0.5 s -> 0.15 s).
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,cache=loose host /host || { echo "HUBO-VCAN-STATUS 90 (no 9p)"; poweroff -f; }
for d in proc sys dev; do mount --bind /$d /host/$d; done
mkdir -p /host/dev/shm && mount -t tmpfs tmpfs /host/dev/shm && mkdir -p /host/dev/shm/tmp
for n in vcan0 vcan1; do ip link add dev $n type vcan && ip link set up $n; done
job=$(cat /proc/cmdline | sed -n 's/.*hubo_job=\([^ ]*\).*/\1/p')
chroot /host /usr/bin/env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root /bin/bash "$job"
status=$?
sync # cache=loose holds the guest's writes (the command's output) until written back
echo "HUBO-VCAN-STATUS $status"
poweroff -f
INIT
  chmod +x "$tree/init"
  (cd "$tree" && find . | cpio -o -H newc --quiet | gzip -1) > "$initrd.tmp" && mv "$initrd.tmp" "$initrd"
  rm -rf "$tree"
fi

# The job: the command, run from here with HUBO_VCAN=1, its output into a file on the host.
job="$work/job-$$.sh"
out="$work/out-$$.log"
{
  echo "cd $(printf '%q' "$PWD")"
  echo "export HUBO_VCAN=1 HUBO_VCAN_VM=1 CARGO_TARGET_DIR=$(printf '%q' "${CARGO_TARGET_DIR:-$root/target}")"
  # Temporary files in guest memory: the host's /tmp is 9p there, too slow for candump logs.
  echo "export TMPDIR=/dev/shm/tmp"
  printf 'exec >%q 2>&1\n' "$out"
  printf '%q ' "$@"; echo
} > "$job"
trap 'rm -f "$job" "$out"' EXIT

echo "vcan: booting a QEMU guest (kernel $kver, TCG) for: $*" >&2
console="$work/console-$$.log"
status=0
timeout --foreground "${HUBO_VCAN_TIMEOUT:-900}" qemu-system-x86_64 -accel tcg,thread=multi -m 2048 -smp 2 -nographic -no-reboot \
  -kernel "/boot/vmlinuz-$kver" -initrd "$initrd" \
  -append "console=ttyS0 quiet panic=-1 hubo_job=$job" \
  -virtfs local,path=/,mount_tag=host,security_model=none,id=host,multidevs=remap \
  > "$console" 2>&1 || status=$?
[ -f "$out" ] && cat "$out"
if [ "$status" -eq 124 ]; then
  tail -20 "$console" >&2; rm -f "$console"; fail "the guest did not finish within ${HUBO_VCAN_TIMEOUT:-900} s"
fi
code=$(sed -n 's/.*HUBO-VCAN-STATUS \([0-9]*\).*/\1/p' "$console" | tail -1)
if [ -z "$code" ]; then
  tail -30 "$console" >&2; rm -f "$console"; fail "the guest ended without a status (qemu exit $status)"
fi
rm -f "$console"
echo "vcan: guest finished, status $code" >&2
exit "$code"
