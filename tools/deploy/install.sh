#!/usr/bin/env bash
# Installs Kestrel on a flight computer: the binaries, the systemd unit, the service
# user, the runtime directory /run/kestrel (the units' TMPDIR: iceoryx2's records, the
# instance locks), the sysctl setting, the udev rule for /dev/cpu_dma_latency, the
# example scenarios.
# Idempotent: a file already in place and identical is left alone ("unchanged"), a
# scenario already in /etc/kestrel is never overwritten (it is yours).
#
#   sudo tools/deploy/install.sh                   install into / and apply
#   tools/deploy/install.sh --dry-run              print what it would do, change nothing
#   sudo tools/deploy/install.sh --prefix /mnt/fc  install into an image; applies nothing
#
# Build first: `cargo build --release` at the workspace root.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
prefix=""
bin_dir="$repo/target/release"
dry_run=0

usage() {
  cat <<EOF
usage: install.sh [--prefix DIR] [--bin-dir DIR] [--dry-run]
  --prefix DIR   install under DIR instead of / (nothing is applied to the running system)
  --bin-dir DIR  where the built binaries are (default: $repo/target/release)
  --dry-run      print every action, change nothing (needs no root)
EOF
}

while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) [ $# -ge 2 ] || { usage >&2; exit 2; }; prefix="${2%/}"; shift 2 ;;
    --prefix=*) prefix="${1#--prefix=}"; prefix="${prefix%/}"; shift ;;
    --bin-dir) [ $# -ge 2 ] || { usage >&2; exit 2; }; bin_dir="$2"; shift 2 ;;
    --bin-dir=*) bin_dir="${1#--bin-dir=}"; shift ;;
    --dry-run) dry_run=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "install.sh: unknown argument: $1" >&2; usage >&2; exit 2 ;;
  esac
done

if [ "$dry_run" -eq 0 ] && [ "$(id -u)" -ne 0 ]; then
  echo "install.sh: run as root (sudo), or with --dry-run to see what it would do" >&2
  exit 1
fi
if [ -n "$prefix" ] && [ ! -d "$prefix" ]; then
  echo "install.sh: --prefix $prefix is not a directory" >&2
  exit 1
fi

binaries=(kestrel kestrel-plant kestrel-rig kestrel-position kestrel-attitude kestrel-logger)
missing=()
for b in "${binaries[@]}"; do
  [ -x "$bin_dir/$b" ] || missing+=("$bin_dir/$b")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install.sh: not built: ${missing[*]}" >&2
  echo "install.sh: run \`cargo build --release\` at $repo first (or give --bin-dir)" >&2
  exit 1
fi

for f in systemd/kestrel@.service systemd/kestrel.sysusers.conf systemd/kestrel.tmpfiles.conf sysctl/90-kestrel.conf udev/60-kestrel.rules README.md; do
  [ -f "$here/$f" ] || { echo "install.sh: $here/$f is missing (an incomplete checkout?)" >&2; exit 1; }
done

say() { if [ "$dry_run" -eq 1 ]; then echo "would $*"; else echo "$*"; fi; }

# put MODE SRC DEST: install SRC as DEST unless DEST is already identical.
put() {
  local mode="$1" src="$2" dest="$prefix$3"
  if [ -f "$dest" ] && cmp -s "$src" "$dest"; then
    echo "unchanged $dest"
    return
  fi
  say "install -m $mode $src $dest"
  [ "$dry_run" -eq 1 ] || install -D -m "$mode" "$src" "$dest"
}

# keep MODE SRC DEST: like put, but an existing DEST is never replaced.
keep() {
  local mode="$1" src="$2" dest="$prefix$3"
  if [ -e "$dest" ]; then
    echo "kept $dest (exists; compare with $src)"
    return
  fi
  say "install -m $mode $src $dest"
  [ "$dry_run" -eq 1 ] || install -D -m "$mode" "$src" "$dest"
}

# apply CMD...: run a command on the live system (only when installing into /).
apply() {
  if [ -n "$prefix" ]; then
    echo "skipped (--prefix): $*"
    return
  fi
  say "run $*"
  [ "$dry_run" -eq 1 ] || "$@"
}

for b in "${binaries[@]}"; do
  put 0755 "$bin_dir/$b" "/usr/local/bin/$b"
done
put 0644 "$here/systemd/kestrel@.service" /etc/systemd/system/kestrel@.service
put 0644 "$here/systemd/kestrel.sysusers.conf" /etc/sysusers.d/kestrel.conf
put 0644 "$here/systemd/kestrel.tmpfiles.conf" /etc/tmpfiles.d/kestrel.conf
put 0644 "$here/sysctl/90-kestrel.conf" /etc/sysctl.d/90-kestrel.conf
put 0644 "$here/udev/60-kestrel.rules" /etc/udev/rules.d/60-kestrel.rules
put 0644 "$here/README.md" /usr/local/share/doc/kestrel/README.md
# `_` becomes `-`: the file name is the unit's instance name, which is also the
# iceoryx2 instance, and that allows no `_` (kestrel@case2-pd flies case2-pd.toml).
for s in "$repo"/config/*.toml; do
  name="$(basename "$s")"
  keep 0644 "$s" "/etc/kestrel/${name//_/-}"
done

if command -v systemd-sysusers >/dev/null 2>&1; then
  apply systemd-sysusers /etc/sysusers.d/kestrel.conf
else
  # No systemd-sysusers: the same user by hand.
  if getent passwd kestrel >/dev/null 2>&1; then
    echo "unchanged user kestrel"
  else
    apply useradd --system --user-group --home-dir /var/lib/kestrel --shell /usr/sbin/nologin --groups dialout kestrel
  fi
fi
if command -v systemd-tmpfiles >/dev/null 2>&1; then
  # /run/kestrel, kestrel's and 0700 (it is made again at every boot).
  apply systemd-tmpfiles --create /etc/tmpfiles.d/kestrel.conf
fi
# The kit before this one had iceoryx2 in /tmp/iceoryx2; nothing uses it any more.
if [ -z "$prefix" ] && [ -d /tmp/iceoryx2 ]; then
  echo "note: /tmp/iceoryx2 is no longer used (Kestrel keeps its files in /run/kestrel); remove it when no old unit runs"
fi
# A kernel that refuses the setting (a container's read-only /proc/sys) is not fatal:
# `kestrel doctor` reports RT throttling on its own.
apply sysctl -p /etc/sysctl.d/90-kestrel.conf || echo "install.sh: warning: sysctl refused; RT throttling stays on" >&2
# The rule names group kestrel, so it is applied once the user exists. No udev (a
# container): the unit's user cannot hold the idle-state request, and `kestrel up`
# says so at start.
if command -v udevadm >/dev/null 2>&1 && [ -d /run/udev ]; then
  apply udevadm control --reload
  apply udevadm trigger --name-match=cpu_dma_latency
else
  echo "skipped (udev is not running): udevadm trigger --name-match=cpu_dma_latency"
fi
if [ -d /run/systemd/system ]; then
  apply systemctl daemon-reload
else
  echo "skipped (systemd is not running): systemctl daemon-reload"
fi

cat <<EOF
done. Next:
  1. the kernel command line, e.g. isolcpus=2,3 nohz_full=2,3 rcu_nocbs=2,3 irqaffinity=0,1
     (tools/deploy/README.md), and reboot;
  2. the scenario's [sched]: require_rt = true and the services on the isolated CPUs
     (/etc/kestrel/case1.toml);
  3. systemctl start kestrel@case1, then journalctl -u kestrel@case1 -f (the doctor's
     table comes first); look at it with
     sudo -u kestrel env TMPDIR=/run/kestrel kestrel topics --instance case1
EOF
