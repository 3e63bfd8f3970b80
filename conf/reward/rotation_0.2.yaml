# The paper's reward with the rotation weight C_r = 0.2 (the rotation-weight study of Ji & Jin 2021).
defaults:
  - full
  - _self_

rotation: 0.2  # C_r
