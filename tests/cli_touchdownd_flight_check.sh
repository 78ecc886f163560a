#!/bin/sh
# touchdownd in flight mode as a process, set up as README says: Aravis's
# fake GigE camera on 127.0.0.1, a pty null-modem cable, the flight-computer
# simulator, and the shipped config/flight.yaml with --serial and --record.
# Frames flow, SIGTERM saves the map and exits 0, the recording replays.
# Usage: cli_touchdownd_flight_check.sh TOUCHDOWN TOUCHDOWND SOURCE_DIR
set -u
. "$(dirname "$0")/wait_for.sh"
td="$1"; tdd="$2"; src="$3"
fake=/usr/bin/arv-fake-gv-camera-0.8
if [ ! -x "$fake" ]; then echo "touchdownd-flight-check-skipped ($fake missing)"; exit 0; fi
d=$(mktemp -d)
pids=""
trap 'for p in $pids; do kill -9 $p 2>/dev/null; done; rm -rf "$d"' EXIT
fail() { echo "FAIL: $*"; tail -20 "$d"/*.log 2>/dev/null; exit 1; }
"$fake" -i 127.0.0.1 > "$d/camera.log" 2>&1 & pids="$pids $!"
"$td" pty-bridge "$d/fc" "$d/vision" > "$d/bridge.log" 2>&1 & pids="$pids $!"
wait_for 30 test -e "$d/vision" || fail "no pty bridge"
"$td" flightsim --serial "$d/fc" > "$d/fc.log" 2>&1 & pids="$pids $!"
cd "$d" || fail "cd"
"$tdd" --config "$src/config/flight.yaml" --check-config > check.log 2>&1 || fail "shipped flight.yaml does not validate"
# -v 1: a log line per frame; SIGTERM once 25 frames have been tracked and stamped.
"$tdd" --config "$src/config/flight.yaml" --serial "$d/vision" --record "$d/rec" --state-dir "$d/state" --monitor-port 0 -v 1 \
  > "$d/daemon.log" 2>&1 & p=$!
frames_seen() { [ "$(grep -c '] frame [0-9]* t ' "$d/daemon.log")" -ge 25 ]; }
wait_for 90 frames_seen || fail "fewer than 25 frames tracked in 90 s"
kill -TERM $p; wait $p; rc=$?
[ $rc -eq 0 ] || fail "SIGTERM exit code $rc"
grep -q "SIGTERM: stopping" daemon.log || fail "no orderly stop"
[ -s "$d/state/map.tdmap" ] || fail "no map snapshot after SIGTERM"
[ -s touchdown-out/report.json ] || fail "no report"
grep -q '"mode":"flight"' touchdown-out/report.json || fail "report is not a flight report"
frames=$(sed -n 's/.*"frames":\([0-9]*\),"frames_unstamped".*/\1/p' touchdown-out/report.json)
[ "${frames:-0}" -ge 20 ] || fail "only ${frames:-0} frames reached the pipeline"
"$td" replay "$d/rec" --out "$d/replay" --poses gpsins > replay.log 2>&1 || fail "the recording does not replay"
grep -q "stamped" replay.log || fail "replay did not stamp"
echo "touchdownd-flight-check-ok ($frames frames)"
