#!/usr/bin/env bash
# The reward study of docs/rewards.md: the paper's shared reward (reward=full), difference rewards
# (reward=difference) and potential-based shaping (reward=potential) trained alike at n = 4, 8 and 10, then
# each design's final greedy score and episode length with intervals over replicas, the pre-stated
# comparison with the shared reward, learning curves and the transfer row of each design's size-8 networks.
# Each part finishes in under two hours on a 2-core machine (rates and wall times in docs/rewards.md); a part
# cut off resumes from its checkpoints when run again.
#
# Usage: bash scripts/reward_study.sh PART [PART ...]     (from the repository root, with the virtualenv's
#        python first on PATH, e.g. after `source .venv/bin/activate`)
#
#   all           the three designs at n = 10, 8 and 4 in one sweep (9 jobs, two side by side, the largest
#                 first): 10 replicas x 1,500 episodes each, ε annealed over 15,000 steps (experiment=study,
#                 the same schedule for every design)
#   n4, n8, n10   the same at one team size (3 jobs), into the same sweep folder
#   report        the numbers, figures and transfer rows of the jobs trained so far, into docs/rewards/
set -euo pipefail
REWARDS=full,difference,potential
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }

SWEEP=outputs/sweeps/rewards

train() {  # every design at the team sizes $1 (a comma list), one job per design and size
    stamp "rewards $REWARDS, experiment=study, n = $1: 10 replicas each"
    python train.py -m experiment=study "env.n_agents=$1" "reward=$REWARDS" train.n_seeds=10 \
        train.final_eval_episodes=20 hydra/launcher=local "hydra.sweep.dir=$SWEEP" \
        'hydra.sweep.subdir=${hydra:runtime.choices.reward}_n${env.n_agents}'
}

for p in "$@"; do
    case "$p" in
    all) train 10,8,4 ;;
    n4) train 4 ;;
    n8) train 8 ;;
    n10) train 10 ;;
    report)
        stamp "the study's numbers into docs/rewards/"
        python -m boxpush.studies.rewards "$SWEEP" --out docs/rewards --pivotal 4 8 10 ;;
    *) echo "unknown part: $p (all, n4, n8, n10, report)" >&2; exit 2 ;;
    esac
    stamp "part $p done"
done
