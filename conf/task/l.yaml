# An L: the box lies across the target's top end, its right end flush with the target's right side.
# Quality q = |cos(α − α*)|·|cos(β − β*)| at the goal pose's α*, β* (boxpush/env/task.py); keys as in t.yaml.
name: l
box: {size: [60.0, 150.0], mass: 1.0}
target: {size: [60.0, 210.0], position: [600.0, 400.0], angle_deg: 0.0}
obstacles: []
start: {position: [200.0, 200.0], angle_deg: 0.0, jitter_px: 20.0, jitter_deg: 10.0}
goal:
  face: top
  offset: 45.0              # (150 − 60) / 2 counter-clockwise, to the left: the box overhangs the target's left side
  angle_deg: 90.0           # long axis horizontal, across the target's long axis
