#!/bin/bash
# The monitor page in headless Chromium during a sim mission (touchdownd,
# small camera, fast clock, no automatic approval): a screenshot of the live
# page, then a click on "Approve landing" in the page (its own button and
# script, the token typed into its field) while the planner holds for
# approval, which moves the planner on to the descent and the vehicle lands.
# It also checks the page's live elements (map and camera frame loaded, stage rates and queues).
# Usage: monitor_browser_check.sh TOUCHDOWND SOURCE_DIR  (exit 77, skipped, without chromium)
set -u
tdd="$1"; src="$2"
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then echo "SKIP: no chromium (Debian package chromium)"; exit 77; fi
d=$(mktemp -d)
trap 'kill $pid 2>/dev/null; rm -rf "$d"' EXIT
fail() { echo "FAIL: $*"; tail -30 "$d/tdd.log"; exit 1; }
port=$((20000 + $$ % 20000))
sed -e 's/^camera:.*/camera: {width: 320, height: 240, hfov_deg: 60}/' -e 's/  frame_rate_hz:.*/  frame_rate_hz: 2/' \
  "$src/config/worlds/procedural.yaml" > "$d/world.yaml"
cat > "$d/sim.yaml" <<YAML
mode: sim
camera: sim
sim: {world: $d/world.yaml, enable_agl_m: 100, clock_rate: 8, auto_approve_s: -1, max_mission_s: 900}
state: {dir: $d/state}
output: {dir: $d/mission}
monitor: {port: $port, token: browser-token, max_commands_per_s: 1}
# 320 pixels from 100 m are 0.36 m: no block could vouch for a site (landing.min_fine_known_fraction);
# this check is of the monitor, so the resolution rules are off (the narrowest-obstacle one too).
pipeline: {poses: truth, landing: {min_fine_known_fraction: 0, obstacle_min_radius_m: 0}}
planner: {leg_spacing_m: 60, spiral_radius_m: 30, spiral_turns: 1, spiral_points_per_turn: 10, descent_speed_mps: 2, final_descent_speed_mps: 0.5}
link: {device: ""}
YAML
"$tdd" --config "$d/sim.yaml" > "$d/tdd.log" 2>&1 & pid=$!
status() {  # GET /api/status with bash's /dev/tcp (no curl needed)
  exec 3<>"/dev/tcp/127.0.0.1/$port" 2>/dev/null || return 1
  printf 'GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n' >&3
  cat <&3; exec 3<&-
}
flags="--headless --no-sandbox --disable-gpu --disable-dev-shm-usage --hide-scrollbars --user-data-dir=$d/chrome"
for i in $(seq 1 600); do
  s=$(status 2>/dev/null || true)
  case "$s" in *'"phase":"hold-for-approval"'*) break ;; esac
  kill -0 $pid 2>/dev/null || fail "touchdownd ended before the hold"
  sleep 0.2
done
case "$s" in *hold-for-approval*) ;; *) fail "never reached hold-for-approval";; esac
"$browser" $flags --window-size=1280,900 --virtual-time-budget=3000 --screenshot="$d/monitor.png" "http://127.0.0.1:$port/" > "$d/shot.log" 2>&1
[ -s "$d/monitor.png" ] || fail "no screenshot"
size=$(stat -c %s "$d/monitor.png")
[ "$size" -gt 20000 ] || fail "screenshot only $size bytes"
cp "$d/monitor.png" "${MONITOR_SCREENSHOT:-/tmp/touchdown-monitor.png}" 2>/dev/null || true
# Still holding: nothing approved it yet.
case "$(status)" in *'"phase":"hold-for-approval"'*) ;; *) fail "left the hold before the click";; esac
"$browser" $flags --virtual-time-budget=8000 --dump-dom "http://127.0.0.1:$port/#token=browser-token&click=approve" > "$d/dom.html" 2> "$d/click.log"
grep -q "approve: 200" "$d/dom.html" || fail "the click did not get 200: $(grep -o 'approve: [0-9]* [^<]*' "$d/dom.html")"
# The page's live elements: the map (with the track and the vehicle) and the camera frame loaded,
# the stage table with each stage's rate and queue.
grep -o '<img id="map"[^>]*>' "$d/dom.html" | grep -q 'data-loaded="1"' || fail "the map image did not load"
grep -o '<img id="camera"[^>]*>' "$d/dom.html" | grep -q 'data-loaded="1"' || fail "the camera frame did not load"
grep -q '<th>rate /s</th>' "$d/dom.html" && grep -q '<th>queue</th>' "$d/dom.html" || fail "no stage rates and queues"
[ "$(grep -o '<tr class="stage">' "$d/dom.html" | wc -l)" -ge 4 ] || fail "fewer than 4 stage rows"
grep -q 'Vehicle: ' "$d/dom.html" || fail "no vehicle line"
wait $pid; rc=$?
[ $rc -eq 0 ] || fail "touchdownd exit code $rc"
grep -q "monitor: operator command 1" "$d/tdd.log" || fail "the planner did not get the approval"
grep -q "phase hold-for-approval -> descent" "$d/tdd.log" || fail "no descent after the approval"
grep -q '"landed":true' "$d/mission/report.json" || fail "did not land"
echo "screenshot $size bytes; approval clicked in the page; landed"
echo "monitor-browser-check-ok"
