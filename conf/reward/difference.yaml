# Difference rewards (Wolpert & Tumer 2002): agent i gets D_i = R - R_(-i), the paper's team reward minus the
# team reward of the same step without agent i's push (an exact counterfactual: the world stepped again from
# the same state with the other agents' pushes only). Individual credit for independent learners (algo=iql).
defaults:
  - full
  - _self_

credit: difference
