# `python design.py --help`: what design.py does, its groups and main keys. Hydra's own options: --hydra-help.
app_name: design.py
template: |
  design.py: search designs (reward weights, learner settings, any train.py key) with a persistent Optuna study.

  One worker asks the study for a trial, trains it as a train.py run in outputs/design/<study>/trials/<number>/,
  reports its periodic greedy scores (clearly bad trials are pruned) and its final greedy score, and goes on
  until the study holds design.trials finished trials. Run the same command again to resume a killed search.

  == Config groups (group=option) ==
    design           reward (default) | joint | joint_vdn    the study (joint: QMIX, joint_vdn: VDN): its train.py runs, space, objective, storage
    hydra/launcher   local | slurm    for -m: two workers here (joblib), or Slurm array tasks through submitit

  == Main keys (key=value) ==
    design.study=NAME          the study (storage outputs/design/NAME.db, trials outputs/design/NAME/)
    design.trials=40           finished trials to aim for, over all workers
    design.storage=journal     Optuna's journal file (many workers on a shared file system)
    design.objective=score_and_steps    also minimise env steps to design.target_score (a Pareto front)
    design.pruner=none         never prune
    worker=0,1                 with -m: two workers on one study

  == Examples ==
    python design.py design=reward
    python design.py -m design=reward worker=0,1
    python design.py -m design=reward worker=0,1 hydra/launcher=slurm design.storage=journal
    python -m boxpush.design report outputs/design/reward_n8.db
    python -m boxpush.design confirm outputs/design/reward_n8.db --replicas 10
    optuna-dashboard sqlite:///outputs/design/reward_n8.db

  == Composed configuration (--cfg job prints it) ==
  $CONFIG
