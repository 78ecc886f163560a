#!/bin/sh
# touchdownd in replay mode as a process: --check-config accepts the shipped
# replay config and names a bad key and a bad value; SIGTERM mid-run saves
# the map and exits 0; a restart continues from that snapshot; after SIGKILL
# the last periodic snapshot still loads.
# Usage: cli_touchdownd_check.sh TOUCHDOWN TOUCHDOWND SOURCE_DIR
set -u
. "$(dirname "$0")/wait_for.sh"
td="$1"; tdd="$2"; src="$3"
d=$(mktemp -d)
trap 'rm -rf "$d"' EXIT
fail() { echo "FAIL: $*"; cat "$d"/*.log 2>/dev/null; exit 1; }
"$td" render --world "$src/config/worlds/procedural.yaml" --out "$d/seq" --frames 60 > "$d/render.log" 2>&1 || fail render
cat > "$d/replay.yaml" <<YAML
mode: replay
camera: replay:$d/seq
state: {dir: $d/state, snapshot_interval_s: 0.3}
output: {dir: $d/out}
pipeline: {poses: truth}
YAML
"$tdd" --config "$d/replay.yaml" --check-config > "$d/check.log" 2>&1 || fail "check-config of a good file"
"$tdd" --config "$src/config/replay.yaml" --camera "replay:$d/seq" --check-config > "$d/check2.log" 2>&1 || fail "shipped replay.yaml"
printf 'pipeline: {poses: truth, bogus_key: 1}\n' > "$d/bad1.yaml"
"$tdd" --config "$d/bad1.yaml" --camera "replay:$d/seq" --check-config > "$d/bad1.log" 2>&1 && fail "unknown key accepted"
grep -q "pipeline.bogus_key" "$d/bad1.log" || fail "unknown key not named"
printf 'mode: replay\ncamera: replay:%s\npipeline: {poses: kalman}\n' "$d/seq" > "$d/bad2.yaml"
"$tdd" --config "$d/bad2.yaml" --check-config > "$d/bad2.log" 2>&1 && fail "bad value accepted"
grep -q "got 'kalman'" "$d/bad2.log" || fail "bad value not named"
# SIGTERM mid-run: exit 0, map saved, outputs written.
"$tdd" --config "$d/replay.yaml" > "$d/run1.log" 2>&1 & p=$!
wait_for 60 grep -q "%)" "$d/run1.log" || fail "no progress before SIGTERM"
kill -TERM $p; wait $p; rc=$?
[ $rc -eq 0 ] || fail "SIGTERM exit code $rc"
[ -s "$d/state/map.tdmap" ] || fail "no snapshot after SIGTERM"
[ -s "$d/out/report.json" ] || fail "no report after SIGTERM"
# Restart: continues from the snapshot.
"$tdd" --config "$d/replay.yaml" > "$d/run2.log" 2>&1 & p=$!
wait_for 60 grep -q "%)" "$d/run2.log" || fail "no progress before SIGKILL"
kill -KILL $p; wait $p
grep -q "continuing from" "$d/run2.log" || fail "restart did not load the snapshot"
# After SIGKILL the last periodic snapshot loads (it is never half-written).
"$tdd" --config "$d/replay.yaml" > "$d/run3.log" 2>&1 || fail "run after SIGKILL"
grep -q "continuing from" "$d/run3.log" || fail "snapshot after SIGKILL did not load"
echo "touchdownd-check-ok"
