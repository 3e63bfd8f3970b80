# The paper's reward (Eq. 6-10): R = R_dis + R_rot + R_col + R_goal, shared by all agents.
# Every term is logged by name (episodes.csv, TensorBoard train/<term>); docs/rewards.md has the formulas.
distance: 0.02        # C_d: R_dis = (D_old - D_new) * C_d, D = box-to-target centre distance in px
rotation: 0.1         # C_r: R_rot = (cos(α2 - α1) - rotation_offset) * C_r, the behaviour-regulation reward
rotation_offset: 0.98 # R_rot is positive only while |Δα| < acos(0.98) = 11.5° per step
collision: -10.0      # R_col, in every step in which the box touches a wall
goal: 100.0           # R_goal = goal * q when the box touches the target (the T's q = |sin α| * |cos β|)
# Potential-based shaping (Ng, Harada & Russell 1999), off here: F = γ Φ(s') - Φ(s), with Φ(s') = 0 when s'
# ends the episode (terminated; a time limit is not an end), which leaves the optimal policy unchanged.
potential_distance: 0.0     # w_d: Φ_d(s) = -w_d * D(s); logged as potential_distance
potential_orientation: 0.0  # w_q: Φ_q(s) = w_q * q(s), q the task's goal quality (0..1); potential_orientation
shaping_gamma: null   # γ of F; null: the learner's algo.gamma (the invariance needs the learner's discount)
# Agent i's reward, from the team reward R: shared (the paper: R) or difference (R - R_(-i), R_(-i) the team
# reward of the same step had agent i not pushed, from a counterfactual world stepped beside the real one from
# the same state: env/credit.py). The episode records keep R.
credit: shared        # shared | difference
