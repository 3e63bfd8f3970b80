# @package _global_
# The default: a short protocol that finishes in a few minutes on a 2-core laptop and visibly learns.
# Two replicas of a 4-agent team, 700 episodes each, ε annealed over 5,000 steps instead of 250,000;
# everything else is the paper's Table 2.
env:
  n_agents: 4
train:
  n_seeds: 2
  episodes: 700
  eval_every_steps: 2000
  log_every_steps: 500
  checkpoint_every_steps: 2000
algo:
  eps_steps: 5000
