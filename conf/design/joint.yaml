# QMIX with its own learner settings at n = 8 on the T: does it still spin the box when tuned? (docs/baselines.md
# ran it at IQL's Table 2 settings.) VDN's search is design=joint_vdn (conf/design/joint_vdn.yaml).
study: joint_qmix_n8      # the study's name: its storage outputs/design/<study>.db, its trials outputs/design/<study>/
storage: sqlite           # sqlite | journal | journal:<file> | a database URL (see conf/design/reward.yaml)
trials: 16                # finished trials the study aims for, over all workers
objective: score          # score | score_and_steps (see conf/design/reward.yaml)
target_score: 80.0        # for score_and_steps
train_overrides:          # train.py overrides every trial shares
  - experiment=study
  - algo=qmix
  - algo.learning_starts=128   # at least the largest batch_size below (Table 2: 32, with batch 32)
  - env.n_agents=8
  - train.n_seeds=4
  - train.env_steps=20000
  - train.episodes=100000
  - train.eval_every_steps=4000
  - train.checkpoint_every_steps=4000
params:
  algo.optimizer: {type: categorical, choices: [adam, rmsprop]}  # Adam (as IQL) or RMSprop (QMIX's paper)
  algo.lr: {low: 0.00005, high: 0.003, log: true}           # the learning rate (Table 2: 0.001)
  algo.target_update_steps: {type: int, low: 50, high: 2000, log: true}  # hard target copy period (Table 2: 200)
  algo.eps_steps: {type: int, low: 2000, high: 16000}       # ε annealing length within the 20,000-step budget
  algo.eps_end: {low: 0.01, high: 0.1}                      # ε's floor (Table 2: 0.01)
  algo.batch_size: {type: categorical, choices: [32, 64, 128]}  # team transitions per update (Table 2: 32)
  algo.mixing_embed_dim: {type: categorical, choices: [8, 16, 32, 64]}  # QMIX's mixing width (Rashid et al.: 32)
baseline:                 # enqueued as the first trial of a new study: Table 2's settings (QMIX's width 32)
  algo.optimizer: adam
  algo.lr: 0.001
  algo.target_update_steps: 200
  algo.eps_steps: 8000
  algo.eps_end: 0.01
  algo.batch_size: 32
  algo.mixing_embed_dim: 32
seed: 0                   # trial k trains with seed + k
sampler: tpe              # tpe | random
startup_trials: 8         # random trials before TPE models the results
pruner: median            # median | none
pruner_startup_trials: 6  # trials that finish before any is pruned
pruner_warmup_steps: 16000 # prune at the last evaluation before the end only: in design=reward, scores at 8,000
                          # and 12,000 steps hardly predicted the final one (Spearman 0.20, 0.01; 0.52 at 16,000)
max_retries: 2            # re-queues of a trial whose worker died or was stopped
heartbeat_s: 30           # a running trial records that it is alive this often
stale_after_s: 300        # a running trial silent this long is marked failed and queued again
keep_checkpoints: false   # a finished or pruned trial's checkpoints are deleted
