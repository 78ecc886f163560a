#!/bin/sh
# `touchdown pty-bridge`, `flightsim` and `planner` as separate processes for
# a few seconds: the planner enables at the first STATE and starts the box
# search; all three exit 0 on SIGINT/SIGTERM. Usage: cli_link_check.sh TOUCHDOWN
set -u
. "$(dirname "$0")/wait_for.sh"
td="$1"
d=$(mktemp -d)
trap 'rm -rf "$d"' EXIT
"$td" pty-bridge "$d/fc" "$d/vision" 2> "$d/bridge.log" & bp=$!
wait_for 10 test -e "$d/vision"
"$td" flightsim --serial "$d/fc" --lat 0.33 --lon 6.73 --height 160 --ground-height 100 2> "$d/fc.log" & fp=$!
"$td" planner --serial "$d/vision" --candidate 40,20,100 2> "$d/planner.log" & pp=$!
wait_for 30 grep -q "phase disabled -> box-search" "$d/planner.log"
wait_for 30 grep -q "flight mode 1" "$d/fc.log"
kill -INT $pp; wait $pp; prc=$?
kill -TERM $fp; wait $fp; frc=$?
kill -INT $bp; wait $bp; brc=$?
cat "$d/planner.log" "$d/fc.log" "$d/bridge.log"
echo "exit codes: planner $prc flightsim $frc bridge $brc"
[ $prc -eq 0 ] && [ $frc -eq 0 ] && [ $brc -eq 0 ] || exit 1
grep -q "phase disabled -> box-search" "$d/planner.log" || exit 1
grep -q "flight mode 1" "$d/fc.log" || exit 1
echo "link-check-ok"
