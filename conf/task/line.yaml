# A line: the box continues the target end to end, its long axis along the target's, on the target's top end.
# Quality q = |sin α|·|sin β| (α* = −90°, β* = 90°); keys as in t.yaml.
name: line
box: {size: [60.0, 150.0], mass: 1.0}
target: {size: [60.0, 210.0], position: [600.0, 400.0], angle_deg: 0.0}
obstacles: []
start: {position: [200.0, 200.0], angle_deg: 0.0, jitter_px: 20.0, jitter_deg: 10.0}
goal: {face: top, offset: 0.0, angle_deg: 0.0}
