# QMIX (Rashid et al. 2018): one dueling DQN per agent as in IQL, learned through a monotonic mixing network
# Q_tot = f_s(Q_1..Q_n) whose weights come from hypernetworks of the state (here the shared observation), on the
# team reward (TorchRL's QMixer and QMixerLoss, one mixer per replica; boxpush/learners/joint.py). Everything it
# shares with IQL is Table 2's value, so the comparison changes only how the agents learn.
defaults:
  - qmix_schema            # its typed schema (QMIXConfig in boxpush/learners/joint.py)
  - _self_

name: qmix                 # the algorithm; fixed by the preset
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
mixing_embed_dim: 32       # [QMIX] width of the mixing network's hidden layer (Rashid et al. 2018, and TorchRL's QMixer)
