#!/usr/bin/env bash
# docs/baselines.md end to end: IQL vs VDN vs QMIX at n = 4 and 8, 10 replicas x 1,500 episodes each, the
# study's exploration schedule (experiment=study: ε over 15,000 steps), then final scores with intervals,
# learning curves, and the n = 8 transfer row of each method. About 80 min on 2 cores, from its two halves as they
# ran on 2026-12-14 in two sessions (the three jobs of a size two at a time: n = 8 about 49 min, n = 4 28 min;
# the transfer rows a few minutes).
# Usage: bash scripts/compare_baselines.sh [OUT_DIR]   (default docs/baselines; from the repository root,
# with the virtualenv's python first on PATH, e.g. after `source .venv/bin/activate`)
set -euo pipefail
OUT=${1:-docs/baselines}
SWEEP=outputs/sweeps/baselines
mkdir -p "$OUT"
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }

stamp "train: algo = qmix, vdn, iql x n = 8, 4 (longest first), 10 replicas x 1,500 episodes each"
python train.py -m experiment=study env.n_agents=8,4 algo=qmix,vdn,iql train.n_seeds=10 seed=0 \
    hydra/launcher=local hydra.sweep.dir=$SWEEP 'hydra.sweep.subdir=n${env.n_agents}_${algo.name}'
stamp "archive the six runs (records and results, no networks) into $OUT/runs, which the analysis below can read"
python -m boxpush.analysis.archive $SWEEP --out "$OUT/runs"
stamp "final scores, intervals, differences to IQL, the primary test's outcomes"
python -m boxpush.studies.baselines $SWEEP --out "$OUT"
stamp "learning curves"
for n in 4 8; do
    python plot.py curves $SWEEP/n${n}_iql $SWEEP/n${n}_vdn $SWEEP/n${n}_qmix --out "$OUT/curves_n$n.png"
done
stamp "transfer: the n = 8 row of each method, tested on teams of 1-10 (100 episodes per cell, no noise)"
for a in iql vdn qmix; do
    python evaluate.py "sources=[$SWEEP/n8_$a]" noise=[0.0] output_dir="$OUT/transfer_$a"
done
stamp "done"
