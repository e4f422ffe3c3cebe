# wristctl default mechanism: the 3-motor suspended-tubercle tensegrity wrist.
#
# A first interpretation of the paper's Table 2 and Figure 3, pinned for the golden
# frame logs (tests/test_sim_golden.py) so that a change of the default mechanism does
# not read as a change of the simulator (the figures
# are not in the text, so every coordinate here is an assumption that calibration
# replaces with measured values).  SI units throughout: m, kg, N, N/m, m/s^2.
# Node coordinates are in the frame of the body that carries them; see the README's
# Conventions section for the frames.

# Default mount: joint axis vertical, palm above the forearm.
gravity_m_s2: [0.0, 0.0, -9.81]

# assembly_*: the pose each body has when assembled at neutral; the statics solver
# starts from it when no warm start is given.  The forearm is the world frame.
bodies:
  forearm:
    fixed: true
    mass_kg: 0.35            # assumption; a fixed body's mass does not enter the statics
    com_m: [0.0, 0.0, -0.015]
    assembly_position_m: [0.0, 0.0, 0.0]
    assembly_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]
  carpal:
    fixed: false
    mass_kg: 0.244           # Table 2, m_c
    com_m: [0.0, 0.0, 0.0]   # at its centre
    assembly_position_m: [0.0, 0.0, 0.015]
    assembly_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]
  palm:
    fixed: false
    mass_kg: 0.163           # Table 2, m_p
    com_m: [0.0, 0.0, 0.015] # h_p / 2 above the palm frame origin
    assembly_position_m: [0.0, 0.0, 0.030]
    assembly_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]

# Tendon nodes at radius w/2 = 25 mm: N1 +y, N2 -x, N3 -y, N4 +x (forearm, z = 0) and
# N5..N8 above them on the palm (palm frame, z = 0).  Carpal nodes at radius
# w_c/2 = 10 mm at 45, 135, 225, 315 deg: N9..N12 at z = -h_c/2, N13..N16 at +h_c/2.
nodes:
  N1: {body: forearm, position_m: [0.0, 0.025, 0.0]}
  N2: {body: forearm, position_m: [-0.025, 0.0, 0.0]}
  N3: {body: forearm, position_m: [0.0, -0.025, 0.0]}
  N4: {body: forearm, position_m: [0.025, 0.0, 0.0]}
  N5: {body: palm, position_m: [0.0, 0.025, 0.0]}
  N6: {body: palm, position_m: [-0.025, 0.0, 0.0]}
  N7: {body: palm, position_m: [0.0, -0.025, 0.0]}
  N8: {body: palm, position_m: [0.025, 0.0, 0.0]}
  N9: {body: carpal, position_m: [0.0070710678, 0.0070710678, -0.03]}
  N10: {body: carpal, position_m: [-0.0070710678, 0.0070710678, -0.03]}
  N11: {body: carpal, position_m: [-0.0070710678, -0.0070710678, -0.03]}
  N12: {body: carpal, position_m: [0.0070710678, -0.0070710678, -0.03]}
  N13: {body: carpal, position_m: [0.0070710678, 0.0070710678, 0.03]}
  N14: {body: carpal, position_m: [-0.0070710678, 0.0070710678, 0.03]}
  N15: {body: carpal, position_m: [-0.0070710678, -0.0070710678, 0.03]}
  N16: {body: carpal, position_m: [0.0070710678, -0.0070710678, 0.03]}

# q1..q4: active tendons, forearm node to the palm node above it; rest length is the
# neutral q_n = 30 mm and is what the motors change.  Stiffness is an assumption
# (rope plus printed-frame compliance).
# q5..q12: forearm node to the two lower carpal nodes 45 deg either side of it;
# q13..q20: palm node to the two upper carpal nodes likewise.  800 N/m is Table 2's S;
# the 15 mm free length is an assumption.  damping is for dynamics only (Table 2's C).
elements:
  - {name: q1, kind: tendon, nodes: [N1, N5], stiffness_N_per_m: 20000.0, rest_length_m: 0.030, tension_only: true}
  - {name: q2, kind: tendon, nodes: [N2, N6], stiffness_N_per_m: 20000.0, rest_length_m: 0.030, tension_only: true}
  - {name: q3, kind: tendon, nodes: [N3, N7], stiffness_N_per_m: 20000.0, rest_length_m: 0.030, tension_only: true}
  - {name: q4, kind: tendon, nodes: [N4, N8], stiffness_N_per_m: 20000.0, rest_length_m: 0.030, tension_only: true}
  - {name: q5, kind: spring, nodes: [N1, N9], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q6, kind: spring, nodes: [N1, N10], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q7, kind: spring, nodes: [N2, N10], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q8, kind: spring, nodes: [N2, N11], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q9, kind: spring, nodes: [N3, N11], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q10, kind: spring, nodes: [N3, N12], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q11, kind: spring, nodes: [N4, N12], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q12, kind: spring, nodes: [N4, N9], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q13, kind: spring, nodes: [N5, N13], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q14, kind: spring, nodes: [N5, N14], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q15, kind: spring, nodes: [N6, N14], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q16, kind: spring, nodes: [N6, N15], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q17, kind: spring, nodes: [N7, N15], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q18, kind: spring, nodes: [N7, N16], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q19, kind: spring, nodes: [N8, N16], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}
  - {name: q20, kind: spring, nodes: [N8, N13], stiffness_N_per_m: 800.0, rest_length_m: 0.015, tension_only: true, damping_N_s_per_m: 10.0}

# Joint-side transmission (paper section 5.1).  The motor-side units (gear ratio,
# screw lead, sign, zero offset) are per drive in motors.yaml.
transmission:
  capstan_radius_m: 0.010   # assumption
  pulley_ratio: 2.0         # movable pulley: nut travel d shortens each tendon by 2 d
  # A positive capstan angle shortens the first tendon and lengthens the second, so a
  # positive M1 tilts the palm positively about +x and a positive M2 about +y.
  capstans:
    M1: [q3, q1]
    M2: [q4, q2]
  screw:
    M3: [q1, q2, q3, q4]     # positive nut travel shortens all four (stiffer)
  # What `wristctl calibrate fit` measures per motor: gain scales the motor's nominal
  # effect on its tendons (effective capstan radius, pulley ratio); zero_offset is the
  # joint coordinate [rad | m] at which the tendons have the rest lengths above.
  corrections:
    M1: {gain: 1.0, zero_offset_rad: 0.0}
    M2: {gain: 1.0, zero_offset_rad: 0.0}
    M3: {gain: 1.0, zero_offset_m: 0.0}

limits:
  min_remaining_tendon_length_m: 0.003  # paper 5.2: keep 3 mm so palm and forearm never touch
  tension_min_N: 0.2                    # no tendon may go slack while the joint is driven
  tension_max_N: 60.0                   # assumption: rope and printed anchors

solver:
  force_tolerance_N: 1.0e-9
  moment_tolerance_Nm: 1.0e-10
  max_iterations: 60
