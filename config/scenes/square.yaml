# Paper 5.2(b): from neutral, the limit tilt about x, then about y, then the other two
# symmetric limits in turn, and back to neutral (the x-y track of its Figure 14).
# "The limit angle" is the model's: each limit waypoint goes along its azimuth
# (0 deg tilts about +x, 90 deg about +y) to tilt_fraction_of_limit times the largest
# tilt reachable there at the scene's stiffness with every constraint holding
# (tensions, 3 mm of tendon, body contact, motor ranges), found when the scene is
# prepared for a model.  The 0.8 keeps a fifth of the limit as margin for the path
# between waypoints and the plant's dynamics.  250 N/m: near the neutral stiffness
# (247 N/m), where Fig. 10 of the paper has its widest range of motion (~30 deg).
name: square
description: the four symmetric limit tilts in turn, then neutral
space: task
moves: [M1, M2, M3]
stiffness_changes: false
ik_method: path     # exact inverse along the planned path, first order between
tilt_fraction_of_limit: 0.8
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 250.0, dwell_s: 1.0}
  - {limit_azimuth_deg: 0.0, dwell_s: 1.5}
  - {limit_azimuth_deg: 90.0, dwell_s: 1.5}
  - {limit_azimuth_deg: 180.0, dwell_s: 1.5}
  - {limit_azimuth_deg: 270.0, dwell_s: 1.5}
  - {tilt_deg: [0.0, 0.0], dwell_s: 1.0}
