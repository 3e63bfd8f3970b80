# Potential-based shaping of distance and orientation in place of the paper's R_dis and R_rot:
# R = F_d + F_q + R_col + R_goal, F = γ Φ(s') - Φ(s) (Φ = 0 after a terminal step), Φ_d = -w_d * D,
# Φ_q = w_q * q. Unlike R_rot, F cannot change which policy is optimal (Ng et al. 1999); w_d equals the
# paper's C_d, and w_q = 10 makes turning from the worst to the best orientation worth a tenth of the goal.
defaults:
  - full
  - _self_

distance: 0.0
rotation: 0.0
potential_distance: 0.02
potential_orientation: 10.0
