#!/usr/bin/env bash
# docs/baselines.md end to end: IQL vs VDN vs QMIX at n = 4 and 8, 10 replicas x 1,500 episodes each, the
# study's exploration schedule (experiment=study: ε over 15,000 steps), then final scores with intervals and
# the primary test's outcomes, learning curves, and the n = 8 transfer row of each method.
# Usage: bash scripts/compare_baselines.sh [OUT_DIR [PART...]]   (OUT_DIR default docs/baselines; from the
# repository root, with the virtualenv's python first on PATH, e.g. after `source .venv/bin/activate`)
# Parts (default: all three, in this order), each small enough for one session; n8 and n4 leave their runs
# archived in OUT_DIR/runs (records and results, no networks: commit them), which `report` reads, so the
# parts may run on different machines:
#   n8      train the three methods at n = 8 (two jobs at a time), archive them, and evaluate each method's
#           transfer row (it needs the networks, which live in outputs/ only)
#   n4      the same at n = 4, without a transfer row
#   report  baselines.json/.csv, replicas.csv and the curves, from OUT_DIR/runs
# Times (AMD EPYC Zen 4, 2026-12-22): n8 47 min; n4 39 min after resuming a fifth of the way in (Zen 3,
# 2026-12-14: 28 min whole); report under a minute.
set -euo pipefail
OUT=${1:-docs/baselines}
shift || true
PARTS=("$@")
[ ${#PARTS[@]} -gt 0 ] || PARTS=(n8 n4 report)
for part in "${PARTS[@]}"; do  # every part checked before any trains
    case "$part" in n8 | n4 | report) ;; *) echo "compare_baselines.sh: unknown part '$part' (n8, n4, report)" >&2; exit 2 ;; esac
done
SWEEP=outputs/sweeps/baselines
mkdir -p "$OUT"
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }

train_size() {  # N: qmix, vdn, iql at team size N (longest first), then their archive
    stamp "train: algo = qmix, vdn, iql at n = $1, 10 replicas x 1,500 episodes each"
    python train.py -m experiment=study env.n_agents=$1 algo=qmix,vdn,iql train.n_seeds=10 seed=0 \
        hydra/launcher=local hydra.sweep.dir=$SWEEP 'hydra.sweep.subdir=n${env.n_agents}_${algo.name}'
    stamp "archive the three runs of n = $1 into $OUT/runs"
    python -m boxpush.analysis.archive $SWEEP/n$1_iql $SWEEP/n$1_vdn $SWEEP/n$1_qmix --out "$OUT/runs"
}

for part in "${PARTS[@]}"; do
    case "$part" in
    n8)
        train_size 8
        stamp "transfer: the n = 8 row of each method, tested on teams of 1-10 (100 episodes per cell, no noise)"
        for a in iql vdn qmix; do
            python evaluate.py "sources=[$SWEEP/n8_$a]" noise=[0.0] output_dir="$OUT/transfer_$a"
        done ;;
    n4) train_size 4 ;;
    report)
        stamp "final scores, intervals, differences to IQL, the primary test's outcomes (from $OUT/runs)"
        python -m boxpush.studies.baselines "$OUT/runs" --out "$OUT"
        stamp "learning curves"
        for n in 4 8; do
            python plot.py curves "$OUT/runs/n${n}_iql" "$OUT/runs/n${n}_vdn" "$OUT/runs/n${n}_qmix" --out "$OUT/curves_n$n.png"
        done ;;
    esac
done
stamp "done"
