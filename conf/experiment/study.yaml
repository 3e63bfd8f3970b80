# @package _global_
# The reproduction study of docs/reproduction.md, cut to what one 2-core machine trains in about an hour:
# 1,500 episodes per replica instead of 16,000 (about 10x shorter), ε annealed over 15,000 steps instead of
# 250,000 (the same share of a run: ε reaches its floor after roughly the first third to half of the
# episodes), 6 replicas per job (override train.n_seeds). Everything else is the paper's Table 2.
train:
  n_seeds: 6
  episodes: 1500
  eval_every_steps: 5000
  eval_episodes: 10
  final_eval_episodes: 20
  checkpoint_every_steps: 10000
algo:
  eps_steps: 15000
