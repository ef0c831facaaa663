#!/usr/bin/env bash
# Issue 17, section 1: N consecutive fresh-clone CI runs (`bash .ci/run`) with two
# CPU-bound processes beside them, the load under which the suite once flaked.
#
#   bench/ci_under_load.sh [N]        (default 10; each run is a full CI: ~10 min quiet)
#
# Each run clones this repository's HEAD into a fresh temporary directory (no .venv,
# nothing cached: what CI sees), runs `bash .ci/run` there and prints its wall time and
# result; the log of a failed run is kept and its path printed. The two hogs
# (`python3 -c 'while 1: pass'`) start before the first run and are ended, by their own
# pids, when the script exits, however it exits. Last line: `ci_under_load: P/N passed`.
set -uo pipefail

N=${1:-10}
case "$N" in ''|*[!0-9]*|0) echo "usage: $0 [N > 0]" >&2; exit 2 ;; esac
REPO=$(cd "$(dirname "$0")/.." && pwd)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/ci_under_load.XXXXXX")
HOGS=()

cleanup() {
    for pid in "${HOGS[@]}"; do kill "$pid" 2>/dev/null; done
    for pid in "${HOGS[@]}"; do wait "$pid" 2>/dev/null; done
    rmdir "$WORK" 2>/dev/null   # kept only when it holds a failed run's log
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

for _ in 1 2; do
    python3 -c 'while 1: pass' &
    HOGS+=($!)
done
echo "ci_under_load: $N runs of bash .ci/run on fresh clones of $(git -C "$REPO" rev-parse --short HEAD), hogs ${HOGS[*]}, work dir $WORK"

passed=0
for i in $(seq 1 "$N"); do
    clone="$WORK/run$i"
    git clone -q --no-hardlinks "$REPO" "$clone" || { echo "run $i: clone failed"; continue; }
    started=$(date +%s)
    if (cd "$clone" && bash .ci/run) > "$WORK/run$i.log" 2>&1; then
        result=pass
        passed=$((passed + 1))
    else
        result="FAIL (log $WORK/run$i.log: $(grep -E '^(FAILED|ERROR) ' "$WORK/run$i.log" | head -3 | tr '\n' ' '))"
    fi
    echo "run $i: $(( $(date +%s) - started )) s, $result"
    if [ "$result" = pass ]; then
        rm -rf "$clone" "$WORK/run$i.log"   # a fresh .venv is ~1 GB: keep only failures
    else
        rm -rf "$clone"
    fi
done
echo "ci_under_load: $passed/$N passed"
