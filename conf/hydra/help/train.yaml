# `python train.py --help`: what train.py does, its groups and main keys. Hydra's own options: --hydra-help.
app_name: train.py
template: |
  train.py: train a team of dueling-DQN agents to push the box into a T (Ji & Jin), or into another task's goal.

  One run trains train.n_seeds replicas of an env.n_agents-agent team side by side and writes its folder
  outputs/runs/<date>/<time>_<token>_<experiment>_n<agents>_<reward>_s<seed>/: run.json, episodes.csv,
  tb/ (TensorBoard; see logger=), checkpoint.pt, final_networks.pt and result.json (the final greedy score).

  == Config groups (group=option) ==
    experiment       quick (default) | paper | paper_small | study | study_sizes   a named protocol
    reward           full (default) | no_rotation | rotation_0.05 | rotation_0.2 | difference | potential | goal_only    the reward design
    task             t (default) | l | line | t_obstacles | t_passage | t_moving_target    bodies, start, goal
    env              default    the world: team size, arena, physics, sensor, wall rule, step cap
    algo             iql (default) | vdn | qmix    the learner: independent (the paper's), VDN or QMIX
    train            default    run length, replicas, evaluation, logging, checkpoints
    logger           tensorboard (default) | csv | wandb | mlflow    where the scalars go (TorchRL's loggers)
    hydra/launcher   local | slurm    for -m sweeps: joblib on this machine, or Slurm through submitit

  == Main keys (key=value) ==
    env.n_agents=8          team size n
    train.n_seeds=10        replicas trained side by side in one process
    train.episodes=1500     training episodes per replica
    reward.rotation=0.05    rotation-reward weight C_r
    reward.credit=difference    each agent's own (difference) reward instead of the team's
    algo.eps_steps=15000    env steps over which ε anneals to algo.eps_end
    seed=3                  seeds the whole run
    hydra.run.dir=PATH      the run folder (an existing one: resume it)

  == Examples ==
    python train.py
    python train.py experiment=paper env.n_agents=8 train.n_seeds=10 reward=no_rotation
    python train.py task=l task.start.jitter_px=0      # another assembly (conf/task/l.yaml), fixed start
    python train.py -m reward=full,difference,potential env.n_agents=8 hydra/launcher=local
    python train.py -m env.n_agents=1,2,4,8 seed=0,1 hydra/launcher=local
    python train.py --cfg job        # print the composed configuration and exit

  Resume a run with its own command plus hydra.run.dir=<its folder>. Every key is documented in its file
  under conf/ (conf/env/default.yaml, conf/train/default.yaml, ...); README.md describes runs, sweeps and
  outputs, docs/reliability.md resuming and every refusal. Hydra's own options: --hydra-help.
