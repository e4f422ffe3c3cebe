# The simulation's conical motion, paper eq. (9)-(12): q_i = q_n + A sin(f t + 2 pi i/4).
# With the capstans this is theta1 = (A/r) cos(f t), theta2 = -(A/r) sin(f t): constant
# deflection, the palm's tilt axis turning once per period.  Table 2 has f = 2 1/s
# (period pi s).  A = 8 mm turns the capstans +-46 deg (inside motors.yaml's
# +-100 deg); the paper's A_q = q_n = 30 mm would need +-172 deg and drives each
# tendon's rest length through 0, which the controller's limits refuse (wristctl paper
# runs that cone on the model alone).
name: cone
description: conical motion at constant deflection (paper eq. 9)
space: motor
moves: [M1, M2]
stiffness_changes: false
pattern: {type: cone, amplitude_mm: 8.0, period_s: 3.14159265, cycles: 3.0}
