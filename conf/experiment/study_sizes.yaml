# @package _global_
# The team-size study of docs/reproduction.md (Fig. 5 and the transfer matrix), cut to what one 2-core
# machine trains for all 10 team sizes in about an hour: 500 episodes per replica instead of 16,000, ε
# annealed over 5,000 steps instead of 250,000, 5 replicas per job. Everything else is the paper's Table 2.
train:
  n_seeds: 5
  episodes: 500
  eval_every_steps: 5000
  eval_episodes: 10
  final_eval_episodes: 20
  checkpoint_every_steps: 10000
algo:
  eps_steps: 5000
