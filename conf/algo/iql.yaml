# Independent deep Q-learning with one dueling DQN per agent: the paper's Table 2.
defaults:
  - iql_schema             # its typed schema (IQLConfig in boxpush/learners/iql.py)
  - _self_

name: iql                  # the algorithm; fixed by the preset (pick another with algo=vdn or algo=qmix)
hidden: [64, 128]          # [paper] (75, 64, 128, 6): two ReLU layers, then V(1) and A(6) heads
gamma: 0.99                # [paper] discount factor
lr: 0.001                  # [paper] learning rate (Adam; the paper does not name the optimiser)
buffer_size: 1000          # [paper] replay memory per agent, in transitions
batch_size: 32             # [paper] minibatch per agent per update
learning_starts: 32        # updates start once this many transitions are stored (one update per env step)
eps_init: 1.0              # [paper] ε at the start
eps_end: 0.01              # [paper] ε after annealing
eps_steps: 250000          # [paper] linear annealing over this many env steps
target_update_steps: 200   # [paper] hard target-network copy every 200 env steps
double_dqn: false          # the paper's target is max_a Q_target(s', a) (Eq. 3); true: Double DQN
update: auto               # how the loss and its gradients are computed (the same algorithm; the numbers agree up to
                           # float32 rounding): native = one compiled C loop over the networks, forward, backward and
                           # Adam of each while it is in cache (boxpush/learners/native.py; built with the machine's C
                           # compiler on first use, cached in ~/.cache/boxpush); fused = the forward and backward
                           # written out in PyTorch operators over all networks at once (dqn_update.py); autograd =
                           # TorchRL's DQNLoss and autograd, the reference both are tested against, several times
                           # slower; auto = the faster of native and fused on this machine for this run's shape,
                           # timed once (about a second) and cached beside the kernel (auto_update.py; run.json
                           # records the choice and why), fused where the kernel does not build
