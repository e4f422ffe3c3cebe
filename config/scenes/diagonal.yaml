# Paper 5.2(c): both axes together to the limit on one side, then the other, then back.
# The limits are the model's along the x-y diagonals (azimuth 45 and 225 deg) at the
# scene's stiffness; the scene goes to tilt_fraction_of_limit of them (see square.yaml).
name: diagonal
description: both tilt axes together to both limits and back to neutral
space: task
moves: [M1, M2, M3]
stiffness_changes: false
ik_method: path     # exact inverse along the planned path, first order between
tilt_fraction_of_limit: 0.8
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 250.0, dwell_s: 1.0}
  - {limit_azimuth_deg: 45.0, dwell_s: 1.5}
  - {limit_azimuth_deg: 225.0, dwell_s: 1.5}
  - {tilt_deg: [0.0, 0.0], dwell_s: 1.0}
