# @package _global_
# The paper's protocol as written (Table 2): 16,000 episodes per replica, ε annealed over 250,000 steps.
# One replica of an 8-agent team takes hours on a laptop core; use train.n_seeds to train several at once.
train:
  episodes: 16000
  eval_every_steps: 20000
  checkpoint_every_steps: 20000
algo:
  eps_steps: 250000
