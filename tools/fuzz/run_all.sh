#!/usr/bin/env bash
# Longer fuzzing runs of every harness: tools/fuzz/run_all.sh [seconds per target] [parallel jobs]
# Each target's log (libFuzzer's, ending in its totals) is runs/fuzz/<target>.log; crash inputs
# land in runs/fuzz/<target>/crash-*. Exit status: non-zero if any target crashed.
set -u
cd "$(dirname "$0")/../.."
seconds="${1:-300}"
jobs="${2:-2}"
python="${PYTHON:-.venv/bin/python}"
mkdir -p runs/fuzz
targets="hil_autopilot hil_plant gcs_server dronecan_frames config_loader mission_loader mcap_reader"
printf '%s\n' $targets | xargs -P "$jobs" -I{} sh -c \
    "$python tools/fuzz/{}.py -max_total_time=$seconds -timeout=30 > runs/fuzz/{}.log 2>&1; echo \"{}: exit \$?\""
status=0
for t in $targets; do
    line=$(grep -E '^Done [0-9]+ (runs )?in' "runs/fuzz/$t.log" | tail -1)
    crashes=$(ls runs/fuzz/$t/crash-* runs/fuzz/$t/timeout-* 2>/dev/null | wc -l)
    echo "$t: ${line:-no totals (see runs/fuzz/$t.log)}; crash/timeout inputs: $crashes"
    [ "$crashes" -eq 0 ] || status=1
done
exit $status
