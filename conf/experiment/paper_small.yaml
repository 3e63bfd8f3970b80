# @package _global_
# The paper's protocol cut to one 2-core machine: the whole study (10 team sizes x 2 reward presets,
# 3 replicas each) in well under an hour with hydra/launcher=local. Table 2 unchanged except the run length:
# 300 episodes per replica instead of 16,000, ε annealed over 4,000 steps instead of 250,000.
train:
  n_seeds: 3
  episodes: 300
  eval_every_steps: 5000
  eval_episodes: 10
  final_eval_episodes: 20
  checkpoint_every_steps: 5000
algo:
  eps_steps: 4000
