# An example "true rig" for the virtual wrist (`--plant`): what calibration must find.
# Screw gain -15 %, capstan gains -8 % / +5 %, zero offsets of 2.86 deg, -2.01 deg and
# 0.5 mm, springs +10 % (880 N/m), tendons -20 % (664.5 N/m against the 830.6 N/m that
# wrist.yaml identified from the paper: twice the lower half of its profile interval,
# 745.9 .. 964.1 N/m).
# Used by the calibration acceptance test and tools/bench_calibration.py; try it with
#   wristctl calibrate zero --plant config/plants/perturbed.yaml --out zero.yaml
transmission:
  corrections:
    M1: {gain: 0.92, zero_offset_rad: 0.05}
    M2: {gain: 1.05, zero_offset_rad: -0.035}
    M3: {gain: 0.85, zero_offset_m: 0.0005}
elements:
  - {name: q1, stiffness_N_per_m: 664.5}
  - {name: q2, stiffness_N_per_m: 664.5}
  - {name: q3, stiffness_N_per_m: 664.5}
  - {name: q4, stiffness_N_per_m: 664.5}
  - {name: q5, stiffness_N_per_m: 880.0}
  - {name: q6, stiffness_N_per_m: 880.0}
  - {name: q7, stiffness_N_per_m: 880.0}
  - {name: q8, stiffness_N_per_m: 880.0}
  - {name: q9, stiffness_N_per_m: 880.0}
  - {name: q10, stiffness_N_per_m: 880.0}
  - {name: q11, stiffness_N_per_m: 880.0}
  - {name: q12, stiffness_N_per_m: 880.0}
  - {name: q13, stiffness_N_per_m: 880.0}
  - {name: q14, stiffness_N_per_m: 880.0}
  - {name: q15, stiffness_N_per_m: 880.0}
  - {name: q16, stiffness_N_per_m: 880.0}
  - {name: q17, stiffness_N_per_m: 880.0}
  - {name: q18, stiffness_N_per_m: 880.0}
  - {name: q19, stiffness_N_per_m: 880.0}
  - {name: q20, stiffness_N_per_m: 880.0}
