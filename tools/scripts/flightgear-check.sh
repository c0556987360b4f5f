#!/usr/bin/env bash
# The FlightGear link against real FlightGear, headless: installs FlightGear, Xvfb and
# D-Bus if missing (about 1.3 GB; CI does not), flies a short lockstep case 1 with a
# log, starts `fgfs --fdm=null --native-fdm=socket,in,60,,PORT,udp` under Xvfb with its
# property server, replays the log to it with `kestrel flightgear`, and reads the
# aircraft's position back through FlightGear's own property server: each reading must
# lie on the flown path (tools/tests/ground_check.py fg-props). Exit 0 when it does.
#
#   bash tools/scripts/flightgear-check.sh [--screenshot FILE.png]
#
# Everything it starts is ended by its pid; its scratch directory (mkdtemp) is removed.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
shot=""
if [ "${1:-}" = "--screenshot" ]; then shot="$(realpath -m "$2")"; fi

fgfs=/usr/games/fgfs
if ! [ -x "$fgfs" ] || ! command -v xvfb-run >/dev/null || ! command -v dbus-run-session >/dev/null; then
  echo "flightgear-check: installing flightgear, xvfb and dbus (about 1.3 GB)"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends flightgear xvfb xauth dbus >/dev/null
fi
kestrel="$repo/target/release/kestrel"
[ -x "$kestrel" ] || (cd "$repo" && cargo build --release -q)

dir="$(mktemp -d "${TMPDIR:-/tmp}/kestrel-fgcheck-XXXXXX")"
fg_pid=""
cleanup() {
  if [ -n "$fg_pid" ]; then kill -- "-$fg_pid" 2>/dev/null || kill "$fg_pid" 2>/dev/null || true; fi
  rm -rf -- "$dir"
}
trap cleanup EXIT

# A free UDP port for the FDM and a TCP one for the property server.
read -r fdm_port props_port < <(python3 -c '
import socket
u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); u.bind(("127.0.0.1", 0))
t = socket.socket(); t.bind(("127.0.0.1", 0))
print(u.getsockname()[1], t.getsockname()[1])')

echo "flightgear-check: a 31 s lockstep case 1, logged"
"$kestrel" up "$repo/config/case1.toml" --duration 31 --log "$dir/flight.mcap" >"$dir/up.log" 2>&1

echo "flightgear-check: FlightGear under Xvfb (FDM udp $fdm_port, properties tcp $props_port)"
mkdir -p "$dir/home/Desktop"
# setsid: FlightGear, Xvfb and D-Bus in a process group of their own, ended as one.
HOME="$dir/home" XDG_RUNTIME_DIR="$dir/home" setsid dbus-run-session -- xvfb-run -a -s "-screen 0 480x360x24" \
  "$fgfs" --fdm=null --native-fdm="socket,in,60,,$fdm_port,udp" --props="$props_port" \
  --airport=KSFO --aircraft=ufo --disable-sound --disable-terrasync --disable-ai-traffic \
  --disable-real-weather-fetch --timeofday=noon --geometry=480x360 --disable-clouds \
  --fog-fastest --disable-random-objects --prop:/sim/menubar/visibility=false \
  >"$dir/fgfs.log" 2>&1 &
fg_pid=$!

echo "flightgear-check: waiting for its property server (a minute or two)"
python3 "$repo/tools/tests/ground_check.py" fg-wait 127.0.0.1 "$props_port"
echo "flightgear-check: the log replayed to it, its position read back"
"$kestrel" flightgear "$dir/flight.mcap" --to "127.0.0.1:$fdm_port" --speed 1 >"$dir/replay.log" 2>&1 &
replay_pid=$!
status=0
python3 "$repo/tools/tests/ground_check.py" fg-props "$dir/flight.mcap" 127.0.0.1 "$props_port" 37.6189 -122.375 4.0 "$dir/home/Desktop" "$shot" || status=$?
kill "$replay_pid" 2>/dev/null || true
if [ -n "$shot" ] && [ -f "$shot" ]; then echo "flightgear-check: screenshot $shot"; fi
[ "$status" = 0 ] && echo "flightgear-check: ok" || { echo "flightgear-check: FAILED"; tail -20 "$dir/fgfs.log"; }
exit "$status"
