# The reward weights at n = 8 on the T: does a search find weights that beat the paper's at this budget?
# Each trial is one train.py run of 4 replicas (their mean is the trial's score: one replica's score spreads
# by about 17 points, so one replica would mostly rank luck); the best design is then confirmed against the
# paper's weights on fresh replicas with held-out seeds (python -m boxpush.design confirm, docs/design_search.md).
study: reward_n8          # the study's name: its storage outputs/design/<study>.db, its trials outputs/design/<study>/
storage: sqlite           # sqlite: outputs/design/<study>.db | journal: outputs/design/<study>.journal (many workers
                          # on a shared file system, e.g. Slurm) | journal:<file> | a database URL (sqlite:///<file>, postgresql://…)
trials: 32                # finished trials (complete, pruned or failed for good) the study aims for, over all workers;
                          # raise it and run again to extend a search
objective: score          # score: the final greedy score (mean over the trial's replicas) at the trial's budget |
                          # score_and_steps: that score and the env steps until a periodic evaluation reached target_score
target_score: 80.0        # for score_and_steps: the score a design should reach fast
train_overrides:          # train.py overrides every trial shares (its budget and protocol); the search adds the rest
  - experiment=study
  - env.n_agents=8
  - train.n_seeds=4       # replicas per trial
  - train.env_steps=20000 # the budget: every replica stops at this env step (about 3 minutes a trial here)
  - train.episodes=100000 # so that the step budget, not the episode count, ends each trial
  - algo.eps_steps=8000   # ε at its floor for the last 60 % of the budget
  - train.eval_every_steps=4000  # periodic greedy evaluations: what the pruner compares
  - train.checkpoint_every_steps=4000  # a killed or pre-empted trial resumes from here
params:                   # the space: <train.py key>: {type: float | int | categorical, low, high, log, step, choices}
  reward.distance: {low: 0.002, high: 0.2, log: true}   # C_d (paper: 0.02 per px)
  reward.rotation: {low: 0.0, high: 0.5}                # C_r (paper: 0.1)
  reward.collision: {low: -50.0, high: 0.0}             # R_col per step touching a wall (paper: -10)
  reward.goal: {low: 10.0, high: 1000.0, log: true}     # R_goal scale (paper: 100)
baseline:                 # enqueued as the first trial of a new study: the paper's weights, inside the search
  reward.distance: 0.02
  reward.rotation: 0.1
  reward.collision: -10.0
  reward.goal: 100.0
seed: 0                   # trial k trains with seed + k (a retried trial keeps its seed); samplers draw from it too
sampler: tpe              # tpe (multivariate, constant liar for parallel workers) | random
startup_trials: 8         # random trials before TPE models the results
pruner: median            # median: stop a trial whose periodic score is below the median of earlier trials at the same
                          # step | none
pruner_startup_trials: 6  # trials that finish before any is pruned
pruner_warmup_steps: 8000 # no pruning while ε is still annealing (as the study in docs/design_search.md ran; its
                          # scores at 8,000 steps hardly predicted the final ones: 16000 prunes only where they did)
max_retries: 2            # a trial whose worker died or was stopped is queued again (it resumes its checkpoint) this often
heartbeat_s: 30           # a running trial records that it is alive this often
stale_after_s: 300        # a running trial silent this long (its worker lost) is marked failed and queued again
keep_checkpoints: false   # a finished or pruned trial's checkpoints are deleted (result, networks and records are kept)
