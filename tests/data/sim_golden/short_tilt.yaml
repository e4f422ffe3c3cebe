# A short task-space scene for the frame-log golden test (tests/test_sim_golden.py):
# neutral, a 10 deg tilt about x, a 10 deg tilt about y, neutral.
name: short_tilt
description: two small tilts and back, for the frame-log golden test
space: task
moves: [M1, M2, M3]
stiffness_changes: false
ik_method: path
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 800.0, dwell_s: 0.2}
  - {tilt_deg: [10.0, 0.0], dwell_s: 0.2}
  - {tilt_deg: [0.0, 10.0], dwell_s: 0.2}
  - {tilt_deg: [0.0, 0.0], dwell_s: 0.2}
