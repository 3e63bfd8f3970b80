# The sparse reward: only R_goal = goal * q at target contact (no distance, rotation or collision term),
# the paper's "terminal rewards alone" that it finds "not enough for agents to successfully find optimal
# policies" (§4, after Fig. 4).
defaults:
  - full
  - _self_

distance: 0.0
rotation: 0.0
collision: 0.0
