#!/usr/bin/env bash
# The task study of docs/tasks.md: every task of conf/task/ trained alike, then each task's final greedy
# score with an interval over replicas, the task transfer matrix and a GIF per task. Each part finishes in
# under two hours on a 2-core machine (rates and wall times in docs/tasks.md). A part cut off resumes from
# its checkpoints when run again.
#
# Usage: bash scripts/task_study.sh PART [PART ...]     (from the repository root, with the virtualenv's
#        python first on PATH, e.g. after `source .venv/bin/activate`)
#
#   n4      n = 4 on every task: 10 replicas x 1,500 episodes, ε annealed over 15,000 steps (the schedule of
#           experiment=study, docs/reproduction.md; the same for every task), two jobs side by side
#   n8      the same at n = 8
#   quick   n = 4 on every task at the quick protocol's budget (700 episodes, ε over 5,000 steps): what a
#           task needs beyond the default run
#   report  the numbers, figures, task transfer matrices and GIFs of the sizes trained so far, and the L's
#           team-size matrix once both sizes are trained, into docs/tasks/ (about 3 minutes)
set -euo pipefail
SWEEPS=outputs/sweeps
TASKS=t,l,line,t_obstacles,t_moving_target
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }

train() {  # every task under experiment $1 at team size $2, into the sweep folder $3
    stamp "tasks $TASKS, experiment=$1, n = $2: 10 replicas each"
    python train.py -m "experiment=$1" "task=$TASKS" "env.n_agents=$2" train.n_seeds=10 \
        train.final_eval_episodes=20 hydra/launcher=local "hydra.sweep.dir=$SWEEPS/$3" \
        'hydra.sweep.subdir=${hydra:runtime.choices.task}_n${env.n_agents}'
}

for p in "$@"; do
    case "$p" in
    n4) train study 4 tasks_n4 ;;
    n8) train study 8 tasks_n8 ;;
    quick) train quick 4 tasks_quick_n4 ;;
    report)
        stamp "the study's numbers into docs/tasks/"
        sweeps=()
        for n in 4 8; do [ -d "$SWEEPS/tasks_n$n" ] && sweeps+=("$SWEEPS/tasks_n$n"); done
        python -m boxpush.studies.tasks "${sweeps[@]}" --out docs/tasks
        if [ -d "$SWEEPS/tasks_n4/l_n4" ] && [ -d "$SWEEPS/tasks_n8/l_n8" ]; then
            stamp "the team-size matrix on the L (trained n = 4 and 8, tested at 2 to 10)"
            python evaluate.py "sources=[$SWEEPS/tasks_n4/l_n4,$SWEEPS/tasks_n8/l_n8]" "test_sizes=[2,4,6,8,10]" \
                "noise=[0.0,0.1]" episodes=100 output_dir=docs/tasks/l_sizes
        fi
        if [ -d "$SWEEPS/tasks_quick_n4" ]; then
            python -m boxpush.studies.tasks "$SWEEPS/tasks_quick_n4" --out docs/tasks/quick \
                --transfer-episodes 0 --no-videos
        fi ;;
    *) echo "unknown part: $p (n4, n8, quick, report)" >&2; exit 2 ;;
    esac
    stamp "part $p done"
done
