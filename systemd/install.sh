#!/usr/bin/env bash
# Installs hubod, hubo-stability and hubo-bridge as system services: the static user and group
# `hubo`, the binaries (built with --release), the units, and /etc/hubo/hubod.toml — a config you
# changed is never overwritten: the new default goes beside it as hubod.toml.new, and this says
# so. The bridge's users file, /etc/hubo/bridge-users (0600, hubo), is made once with the user
# `operator` and a random password; add `user:password` lines for more operators.
#
#   sudo systemd/install.sh            # then: systemctl enable --now hubod hubo-stability
#                                      # and, for remote operators: systemctl enable --now hubo-bridge
#   systemd/install.sh --root DIR      # into DIR (packaging, tests): no user, no systemctl
#   --bin DIR                          # binaries from DIR instead of target/release
set -euo pipefail
root=""
here=$(cd "$(dirname "$0")/.." && pwd)
bin="$here/target/release"
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    --root) root=${2:?--root needs a directory}; shift 2 ;;
    --bin) bin=${2:?--bin needs a directory}; shift 2 ;;
    *) echo "install: unknown argument '$1' (--root DIR, --bin DIR)" >&2; exit 2 ;;
  esac
done
for b in hubod hubo hubo-stability hubo-bridge; do
  [ -x "$bin/$b" ] || { echo "install: $bin/$b missing: cargo build --release --workspace --bins" >&2; exit 1; }
done
if [ -z "$root" ]; then
  [ "$(id -u)" -eq 0 ] || { echo "install: run as root (or --root DIR)" >&2; exit 1; }
  getent group hubo >/dev/null || groupadd --system hubo
  getent passwd hubo >/dev/null || useradd --system --gid hubo --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin hubo
fi
install -d "$root/usr/local/bin" "$root/etc/systemd/system" "$root/etc/hubo" "$root/etc/tmpfiles.d"
install -m 0755 "$bin/hubod" "$bin/hubo" "$bin/hubo-stability" "$bin/hubo-bridge" "$root/usr/local/bin/"
install -m 0644 "$here/systemd/hubod.service" "$here/systemd/hubo-stability.service" \
  "$here/systemd/hubo-bridge.service" "$root/etc/systemd/system/"
# The shared-memory directory: the services and the hubo group's clients, nobody else (made at
# every boot; now too).
echo "d /dev/shm/hubo 0770 hubo hubo -" > "$root/etc/tmpfiles.d/hubo.conf"
[ -z "$root" ] && { systemd-tmpfiles --create "$root/etc/tmpfiles.d/hubo.conf" 2>/dev/null || install -d -m 0770 -o hubo -g hubo /dev/shm/hubo; }
conf="$root/etc/hubo/hubod.toml"
if [ ! -e "$conf" ]; then
  install -m 0640 "$here/daemon/hubod.example.toml" "$conf"
  echo "install: wrote $conf"
elif cmp -s "$conf" "$here/daemon/hubod.example.toml"; then
  echo "install: $conf unchanged"
else
  install -m 0640 "$here/daemon/hubod.example.toml" "$conf.new"
  echo "install: $conf was changed: kept it; the new default is $conf.new (compare them)"
fi
users="$root/etc/hubo/bridge-users"
if [ ! -e "$users" ]; then
  # 24 random characters from the kernel's generator; the file is the bridge's only secret.
  password=$(head -c 18 /dev/urandom | base64 | tr '+/' '-_')
  (umask 077; printf '# hubo-bridge users: one user:password per line\noperator:%s\n' "$password" > "$users")
  echo "install: wrote $users (user operator; give the operator its password for --password-file)"
else
  echo "install: $users kept"
fi
[ -z "$root" ] && { chgrp hubo "$conf"; chown hubo:hubo "$users"; systemctl daemon-reload 2>/dev/null || true; }
echo "install: done; start with: systemctl enable --now hubod hubo-stability"
