# The T behind a wall with one narrow passage: two static boxes from the bottom and top walls leave a 130-px
# gap, which the box passes only lying across it (its 60-px width fits, its 150-px length does not); the 5-px
# slits at the walls are too narrow for it. Keys as in t.yaml.
name: t_passage
box: {size: [60.0, 150.0], mass: 1.0}
target: {size: [60.0, 210.0], position: [600.0, 400.0], angle_deg: 0.0}
obstacles:
  - {size: [40.0, 355.0], position: [400.0, 182.5], angle_deg: 0.0}  # y 5-360, from the bottom wall
  - {size: [40.0, 305.0], position: [400.0, 642.5], angle_deg: 0.0}  # y 490-795: the only way is y 360-490
start: {position: [200.0, 200.0], angle_deg: 0.0, jitter_px: 20.0, jitter_deg: 10.0}
goal: {face: left, offset: 0.0, angle_deg: 90.0}
