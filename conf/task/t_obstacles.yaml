# The T with three static boxes between the start and the target: the sensor reads them as obstacles, and a
# contact is a wall contact (R_col; the episode ends with env.on_wall=end). Keys as in t.yaml.
name: t_obstacles
box: {size: [60.0, 150.0], mass: 1.0}
target: {size: [60.0, 210.0], position: [600.0, 400.0], angle_deg: 0.0}
obstacles:
  - {size: [60.0, 60.0], position: [330.0, 400.0], angle_deg: 0.0}   # across the direct path
  - {size: [60.0, 60.0], position: [420.0, 170.0], angle_deg: 45.0}  # below it, a diamond
  - {size: [50.0, 120.0], position: [430.0, 620.0], angle_deg: 0.0}  # above it
start: {position: [200.0, 200.0], angle_deg: 0.0, jitter_px: 20.0, jitter_deg: 10.0}
goal: {face: left, offset: 0.0, angle_deg: 90.0}
