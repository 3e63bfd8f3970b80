# @package _global_
# The default: a short protocol that finishes in a few minutes on a 2-core laptop and visibly learns.
# Four replicas of a 4-agent team, 400 episodes each, ε annealed over 6,000 steps instead of 250,000.
env:
  n_agents: 4
train:
  n_seeds: 4
  episodes: 400
  eval_every_steps: 2000
  log_every_steps: 500
  checkpoint_every_steps: 2000
algo:
  eps_steps: 6000
