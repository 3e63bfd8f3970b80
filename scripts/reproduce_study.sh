#!/usr/bin/env bash
# The reproduction study of docs/reproduction.md, end to end, as it was run (about 2 h on 2 cores).
# Usage: bash scripts/reproduce_study.sh [OUT_DIR]    (default docs/reproduction; run from the repository root
# with the virtualenv's python first on PATH, e.g. after `source .venv/bin/activate`)
# train.retire_finished=false: the replicas step in lockstep to the end, as they did when the study was run
# (before finished replicas could retire); without it a sweep is faster (17 % less training time for 8 agents
# x 8 replicas x 120 episodes, run side by side) and statistically the same, not draw for draw.
set -euo pipefail
OUT=${1:-docs/reproduction}
SWEEPS=outputs/sweeps
mkdir -p "$OUT"
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }

stamp "Fig. 4: 8 agents x 10 replicas x 1,500 episodes, with and without R_rot (experiment=study)"
python train.py -m experiment=study env.n_agents=8 train.n_seeds=10 reward=full,no_rotation train.retire_finished=false \
    hydra/launcher=local hydra.sweep.dir=$SWEEPS/fig4
stamp "Fig. 5: team sizes 1-10 with R_rot, 5 replicas x 500 episodes each (experiment=study_sizes)"
python train.py -m experiment=study_sizes 'env.n_agents=range(1,11)' reward=full train.retire_finished=false \
    hydra/launcher=local hydra.sweep.dir=$SWEEPS/fig5
stamp "transfer matrix 10 x 10, 100 episodes per cell, noise 0 and 0.1"
python evaluate.py "sources=[$SWEEPS/fig5]" output_dir="$OUT"
stamp "figures and the report's numbers"
python plot.py curves $SWEEPS/fig4/n8_s0_full_j0 $SWEEPS/fig4/n8_s0_no_rotation_j1 --out "$OUT/fig4.png"
python plot.py curves $SWEEPS/fig5 --out "$OUT/curves_all_sizes.png"
python plot.py trajectory $SWEEPS/fig4/n8_s0_full_j0 --out "$OUT/fig3.png"
python -m boxpush.analysis.report --runs $SWEEPS/fig4 $SWEEPS/fig5 --ablation $SWEEPS/fig4 --transfer "$OUT" --out "$OUT" | tee "$OUT/report.txt"
stamp "done"
