# The paper's task: push the box end-on against the middle of the target's long side, forming a T.
# A task is one file like this one (boxpush/env/task.py explains the frames); train with task=<file name>.
# Values the paper states are marked [paper]; the others are our choices (docs/choices.md).
name: t                     # the task's name in run folders, records and figures (the file's name)
box:                        # the moving box the agents push
  size: [60.0, 150.0]       # [paper] width (local x) x length (local y), px
  mass: 1.0                 # [paper] 1 kg; its moment of inertia is m(w²+l²)/12 = 2175
target:                     # the static box to assemble against (the sensor's "target" class)
  size: [60.0, 210.0]       # [paper]
  position: [600.0, 400.0]  # centre, px (the arena is env.arena_size wide, origin bottom left)
  angle_deg: 0.0            # long axis vertical, so the T forms on its left face
  jitter_px: 0.0            # uniform ± jitter of its position per episode (> 0: a target that moves between episodes)
  jitter_deg: 0.0           # uniform ± jitter of its angle per episode
obstacles: []               # static boxes, each {size, position, angle_deg}: sensed and penalised like walls
start:                      # the moving box at reset
  position: [200.0, 200.0]  # centre: 357 px from the T pose, which also needs a 90° turn
  angle_deg: 0.0            # long axis vertical
  jitter_px: 20.0           # uniform ± jitter of the start position per episode (0: the same start every time)
  jitter_deg: 10.0          # uniform ± jitter of the start angle per episode
goal:                       # the moving box's goal pose, in the target's frame
  face: left                # the target's face it touches: left | right (the long sides) | bottom | top (the ends)
  offset: 0.0               # its centre's shift along the face from the face's middle, px (counter-clockwise +)
  angle_deg: 90.0           # its angle relative to the target's: 90 puts its long axis across the face
