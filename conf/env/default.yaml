# The box-pushing world's physics, sensor and episodes; the bodies, the start and the goal are the task
# (conf/task/). Values the paper states are marked [paper]; the others are our choices where the paper is
# silent (see docs/choices.md).
n_agents: 8                 # team size n (the paper studies 1..10; Fig. 3 and 4 use 8)
arena_size: 800.0           # [paper] square world of 800 x 800 px, walls on its border
impulse: 1.0                # [paper] 1 N·s per push, so one push changes the box's speed by 1 px/s
step_seconds: 1.0           # [paper] the world runs 1 s between pushes
substeps: 10                # physics substeps per step; 10 keeps a box at 100+ px/s from tunnelling
sensor_range: 200.0         # [paper] sensor radius around the box centre, px
n_sectors: 24               # [paper] 24 equal sectors of 15°
obs_scalars: [alpha, beta, omega, v]  # the scalars after the 72 sector one-hots, in this order: 76 inputs;
                            # drop one for a 75-input variant (the paper's Table 2 says 75 but lists all four)
on_wall: end                # end: a wall contact ends the episode (with R_col); continue: penalise and go on
max_steps: 150              # step cap: the episode is truncated (no goal reward), ~5x a learned episode
angular_velocity_scale_deg: 10.0  # ω enters the state as ω / (10 °/s)
velocity_scale: 100.0       # v (global x velocity) enters the state as v / (100 px/s)
