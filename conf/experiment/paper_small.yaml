# @package _global_
# The paper's protocol cut to one 2-core machine: the whole study (10 team sizes x 2 reward presets,
# 5 replicas each) in about an hour with hydra/launcher=local. Table 2 unchanged except the run length:
# 600 episodes per replica instead of 16,000, ε annealed over 6,000 steps instead of 250,000.
train:
  n_seeds: 5
  episodes: 600
  eval_every_steps: 5000
  eval_episodes: 10
  final_eval_episodes: 20
  checkpoint_every_steps: 5000
algo:
  eps_steps: 6000
