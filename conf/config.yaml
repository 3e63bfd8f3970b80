# boxpush: one training run. Every key of every group is documented in its YAML file;
# `python train.py --cfg job` prints the composed configuration without running it.
defaults:
  - run_schema        # typed schema (boxpush/config.py): an unknown key or a wrong type fails at start-up
  - env: default      # the world's physics, sensor and episodes (conf/env/default.yaml)
  - task: t           # what is assembled where: t (the paper's T) | l | line | t_obstacles | t_passage | t_moving_target (conf/task/)
  - reward: full      # the reward design: full | no_rotation | rotation_0.05 | rotation_0.2 | difference | potential | goal_only
  - algo: iql         # the learner: iql (independent dueling DQNs, paper Table 2) | vdn | qmix (a joint team value)
  - train: default    # run length, replicas, logging, checkpoints
  - logger: tensorboard  # where the scalars go: tensorboard | csv | wandb | mlflow (TorchRL's loggers; conf/logger/)
  - experiment: quick # a named protocol that overrides the above: quick | paper | paper_small | study | study_sizes
  - override hydra/help: train   # train.py --help (conf/hydra/help/train.yaml)
  - _self_

seed: 0     # seeds the whole run: start jitter, network init, exploration coins, replay sampling
name: ${hydra:runtime.choices.experiment}  # recorded in results; defaults to the experiment's name

hydra:
  job:
    chdir: false
  run:
    # one folder per run, named by what it is; the token keeps runs started in the same second apart
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${boxpush_token:}_${name}_n${env.n_agents}_${hydra:runtime.choices.reward}_s${seed}
  sweep:
    # one folder per multirun (the token is drawn once per launch: two sweeps in one second do not collide)
    dir: outputs/sweeps/${now:%Y-%m-%d}/${now:%H-%M-%S}_${boxpush_token:}
    # readable job folders; the job number keeps jobs apart that differ in other overrides
    subdir: n${env.n_agents}_s${seed}_${hydra:runtime.choices.reward}_j${hydra.job.num}
  callbacks:
    summary:  # summary.csv / summary.json of all jobs when a multirun ends
      _target_: boxpush.training.sweep.SweepSummary
