# The paper's reward (Eq. 6-10): R = R_dis + R_rot + R_col + R_goal, shared by all agents.
distance: 0.02        # C_d: R_dis = (D_old - D_new) * C_d, D = box-to-target centre distance in px
rotation: 0.1         # C_r: R_rot = (cos(α2 - α1) - rotation_offset) * C_r, the behaviour-regulation reward
rotation_offset: 0.98 # R_rot is positive only while |Δα| < acos(0.98) = 11.5° per step
collision: -10.0      # R_col, in every step in which the box touches a wall
goal: 100.0           # R_goal = goal * |sin α| * |cos β| when the box touches the target
