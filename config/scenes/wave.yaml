# Paper 5.2(d): one-direction waves about y; each cycle stiffer and smaller.  Each wave
# goes to tilt_fraction_of_limit of the model's limit about +y and -y at its stiffness
# (see square.yaml), so the amplitude falls as the stiffness rises, as in the paper;
# at least 3 mm of every tendon remains (a constraint of the limit, and checked on
# every command).  The stiffnesses lie in the model's range at neutral (25-1625 N/m,
# `wristctl workspace --tilt-deg 0 0`).
name: wave
description: waves about y with stiffness rising and amplitude falling each cycle
space: task
moves: [M2, M3]
stiffness_changes: true
ik_method: path     # exact inverse along the planned path, first order between
tilt_fraction_of_limit: 0.8
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 250.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 90.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 270.0, dwell_s: 0.5}
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 320.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 90.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 270.0, dwell_s: 0.5}
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 400.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 90.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 270.0, dwell_s: 0.5}
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 500.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 90.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 270.0, dwell_s: 0.5}
  - {tilt_deg: [0.0, 0.0], dwell_s: 1.0}
