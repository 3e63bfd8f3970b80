# The paper's reward with the rotation weight C_r = 0.0 (the ablation of Fig. 4d).
defaults:
  - full
  - _self_

rotation: 0.0  # C_r
