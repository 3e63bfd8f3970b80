#!/usr/bin/env bash
# Training throughput of two checkouts of boxpush, interleaved round by round (this VM drifts by 10-30 %
# within minutes, so only rounds run back to back compare): benchmarks/train_throughput.py of each, with
# the checkout first on PYTHONPATH, printing each round's table rows.
#
# Usage: bash benchmarks/ab_checkouts.sh OLD_CHECKOUT NEW_CHECKOUT [ROUNDS] [-- train_throughput.py args]
#   e.g. git worktree add --detach /tmp/old 022d94a
#        bash benchmarks/ab_checkouts.sh /tmp/old . 7 -- --configs 8x16 --seconds 3 --repeats 2
# Odd rounds run the old checkout first, even rounds the new one (so a drift does not favour either).
set -euo pipefail
old=$(cd "$1" && pwd); new=$(cd "$2" && pwd); rounds=${3:-5}
shift $(( $# < 3 ? $# : 3 )); [ "${1:-}" = "--" ] && shift
python=${PYTHON:-python}
for round in $(seq 1 "$rounds"); do
    order=("old $old" "new $new"); [ $((round % 2)) -eq 0 ] && order=("new $new" "old $old")
    for side in "${order[@]}"; do
        name=${side%% *}; root=${side#* }
        echo "== round $round: $name ($root)"
        (cd "$root" && PYTHONPATH="$root" "$python" benchmarks/train_throughput.py "$@" 2>&1 | grep -E '^\| [0-9]')
    done
done
