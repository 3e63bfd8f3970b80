# The T against a target whose pose is drawn anew each episode: ±60 px in x and y, ±20° (the goal pose
# moves with it), so a policy must steer by α and β instead of replaying one path. Keys as in t.yaml.
name: t_moving_target
box: {size: [60.0, 150.0], mass: 1.0}
target: {size: [60.0, 210.0], position: [600.0, 400.0], angle_deg: 0.0, jitter_px: 60.0, jitter_deg: 20.0}
obstacles: []
start: {position: [200.0, 200.0], angle_deg: 0.0, jitter_px: 20.0, jitter_deg: 10.0}
goal: {face: left, offset: 0.0, angle_deg: 90.0}
