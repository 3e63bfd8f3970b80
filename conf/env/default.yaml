# The box-pushing world. Values the paper states are marked [paper]; the others are our choices where
# the paper is silent (see docs/choices.md).
n_agents: 8                 # team size n (the paper studies 1..10; Fig. 3 and 4 use 8)
arena_size: 800.0           # [paper] square world of 800 x 800 px, walls on its border
box_size: [60.0, 150.0]     # [paper] moving box, width x length in px (local x along the 60-px side)
box_mass: 1.0               # [paper] 1 kg; its moment of inertia is m(w²+l²)/12 = 2175
target_size: [60.0, 210.0]  # [paper] the static target box
target_position: [600.0, 400.0]  # target centre; long axis vertical, so the T forms on its left face
target_angle_deg: 0.0       # target orientation
start_position: [200.0, 200.0]   # box centre at reset: 357 px from the T pose, which also needs a 90° turn
start_angle_deg: 0.0        # box orientation at reset (long axis vertical)
start_jitter_px: 20.0       # uniform ± jitter of the start position per episode (0: the same start every time)
start_jitter_deg: 10.0      # uniform ± jitter of the start angle per episode
impulse: 1.0                # [paper] 1 N·s per push, so one push changes the box's speed by 1 px/s
step_seconds: 1.0           # [paper] the world runs 1 s between pushes
substeps: 10                # physics substeps per step; 10 keeps a box at 100+ px/s from tunnelling
sensor_range: 200.0         # [paper] sensor radius around the box centre, px
n_sectors: 24               # [paper] 24 equal sectors of 15°
include_beta: true          # true: 76 inputs (72 sector one-hots + α, β, ω, v); false drops β: the paper's 75
on_wall: end                # end: a wall contact ends the episode (with R_col); continue: penalise and go on
max_steps: 150              # step cap: the episode is truncated (no goal reward), ~5x a learned episode
angular_velocity_scale_deg: 10.0  # ω enters the state as ω / (10 °/s)
velocity_scale: 100.0       # v (global x velocity) enters the state as v / (100 px/s)
