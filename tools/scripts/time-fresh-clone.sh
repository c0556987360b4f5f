#!/usr/bin/env bash
# Times the README's two commands as a new user meets them: on a fresh clone of this
# repository's HEAD (nothing built), the main job's build and run, then the tests.
# `--repeat N` runs the tests N times in all (the suite's steadiness: any failure stops
# the script); `--ci` then runs `.ci/run` on a second fresh clone. Prints one line per
# step, wall seconds, and removes each clone by its exact path.
#
#   bash tools/scripts/time-fresh-clone.sh [--repeat N] [--ci]
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
base="$(mktemp -d "${TMPDIR:-/tmp}/kestrel-fresh-XXXXXX")"
# 0755, not mktemp's 0700: the security tests run these binaries as a second user.
chmod 0755 "$base"
trap 'rm -rf -- "$base"' EXIT

step=0
seconds() { # label, command...: runs the command in the current directory, prints its wall time
  local label=$1; shift
  local t0 t1 log
  step=$((step + 1)); log="$base/step$step.log"
  t0=$(date +%s.%N)
  if ! "$@" >"$log" 2>&1; then
    echo "$label: FAILED; the end of its output:"; tail -40 "$log"; exit 1
  fi
  t1=$(date +%s.%N)
  printf '%-58s %6.0f s\n' "$label" "$(echo "$t1 - $t0" | bc)"
}

repeat=1 ci=0
while [ $# -gt 0 ]; do
  case $1 in
    --repeat) repeat=$2; shift 2 ;;
    --ci) ci=1; shift ;;
    *) echo "usage: $0 [--repeat N] [--ci]" >&2; exit 2 ;;
  esac
done

git clone -q "$repo" "$base/main"
cd "$base/main"
echo "fresh clone of $(git rev-parse --short HEAD) on $(nproc) CPUs"
seconds "cargo build --release && kestrel up config/case1.toml" \
  bash -c 'cargo build --release && ./target/release/kestrel up config/case1.toml'
seconds "cargo test --workspace --release (after it)" cargo test --workspace --release
for ((i = 2; i <= repeat; i++)); do
  seconds "cargo test --workspace --release (run $i of $repeat)" cargo test --workspace --release
done
if [ "$ci" = 1 ]; then
  git clone -q "$repo" "$base/ci"
  cd "$base/ci"
  seconds ".ci/run (a second fresh clone)" bash .ci/run
fi
