# VDN (Sunehag et al. 2018): one dueling DQN per agent as in IQL, learned through the team value
# Q_tot = sum_i Q_i(s, a_i) on the team reward (TorchRL's VDNMixer and QMixerLoss; boxpush/learners/joint.py).
# Everything it shares with IQL is Table 2's value, so the comparison changes only how the agents learn.
defaults:
  - vdn_schema             # its typed schema (VDNConfig in boxpush/learners/joint.py)
  - _self_

name: vdn                  # the algorithm; fixed by the preset
hidden: [64, 128]          # [paper] (75, 64, 128, 6): two ReLU layers, then V(1) and A(6) heads
gamma: 0.99                # [paper] discount factor
lr: 0.001                  # [paper] learning rate (Adam; the paper does not name the optimiser)
buffer_size: 1000          # [paper] replay memory of the team, in team transitions (IQL: per agent)
batch_size: 32             # [paper] minibatch of team transitions per update (IQL: per agent)
learning_starts: 32        # updates start once this many transitions are stored (one update per env step)
eps_init: 1.0              # [paper] ε at the start
eps_end: 0.01              # [paper] ε after annealing
eps_steps: 250000          # [paper] linear annealing over this many env steps
target_update_steps: 200   # [paper] hard target-network copy every 200 env steps
optimizer: adam            # adam (as IQL; Table 2 does not name it) | rmsprop (QMIX's paper; torch's α 0.99, ε 1e-8)
update: direct             # how the team loss is computed (the same numbers up to float rounding): direct = the
                           # stacked networks' and mixer's own forward, autograd; torchrl = TorchRL's QMixerLoss,
                           # the reference it is tested against, 2-3x slower per update
