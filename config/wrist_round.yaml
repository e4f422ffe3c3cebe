# wristctl mechanism: the 3-motor suspended-tubercle tensegrity wrist of the paper,
# its Table 2 with the parameters the paper does not state identified from section
# 4's NTRT results (the stiffness labels of 4.3 read as N/cm, each stiffness under a
# 0.1 N and a 1 N test load, no contact resting at neutral in any stiffness state) by
# tools/identify_paper.py, which writes this file: do not edit the values by hand,
# re-run the tool.  The 9.5 mm sag of section 5.2 is the prototype's and is not
# fitted here (config/plants/prototype.yaml).  Every value carries its provenance:
# paper (Table 2 or a section), identified (from which numbers, with the interval
# of its profile, each target's tolerance as σ), or assumed (docs/configuration.md
# lists them); `wristctl paper` compares this model with the paper (docs/paper.md).
# Reading (round): Table 2's w, w_c read as diameters, nodes on the rims, the carpal's
# end in a pocket of each plate.
# It meets 9 of the 17 targets `wristctl paper` judges (cost 26.56);
# reading corners: 13 of 17 (cost 13.10)
# reading round-open: 9 of 17 (cost 28.07)
# Calibration (`wristctl calibrate fit`) overlays measured values on top of this file.
# At these values: cone 34.39 deg, limits 32.35 / 34.48 deg, sag 9.124 mm (all: wristctl paper).
#
# SI units throughout: m, kg, N, N/m, N s/m, m/s^2.  Node coordinates are in the
# frame of the body that carries them; see the README's Conventions for the frames.

gravity_m_s2: [0, 0, -9.81]   # default mount: joint axis vertical, palm up (NTRT's set-up)

# assembly_*: the pose each body has when assembled at neutral; the statics solver
# starts from it when no warm start is given.  The forearm is the world frame.
bodies:
  forearm:
    fixed: true
    mass_kg: 0.35   # assumed; a fixed body's mass does not enter the statics
    com_m: [0, 0, -0.00243891]   # plate centre: node inset - h/2 (Table 2 h, identified inset)
    assembly_position_m: [0, 0, 0]   # solver cold start (any nearby pose)
    assembly_quaternion_wxyz: [1, 0, 0, 0]
  carpal:
    fixed: false
    mass_kg: 0.244   # Table 2, m_c
    com_m: [0, 0, 0]   # its centre (symmetric body)
    assembly_position_m: [0, 0, 0.015]   # solver cold start (any nearby pose)
    assembly_quaternion_wxyz: [1, 0, 0, 0]
  palm:
    fixed: false
    mass_kg: 0.163   # Table 2, m_p
    com_m: [0, 0, 0.00243891]   # plate centre: h/2 - node inset (Table 2 h, identified inset)
    assembly_position_m: [0, 0, 0.03]   # solver cold start (any nearby pose)
    assembly_quaternion_wxyz: [1, 0, 0, 0]

# Tendon nodes on the plates' rims: N1 +y, N2 -x, N3 -y, N4 +x (forearm) and
# N5..N8 above them on the palm, in each plate's node plane.  Carpal nodes at 45,
# 135, 225, 315 deg: N9..N12 below its centre, N13..N16 above (paper Fig. 3 topology).
nodes:
  N1: {body: forearm, position_m: [0, 0.025, 0]}   # radius 25 mm = w/2 (Table 2)
  N2: {body: forearm, position_m: [-0.025, 0, 0]}   # radius 25 mm = w/2 (Table 2)
  N3: {body: forearm, position_m: [0, -0.025, 0]}   # radius 25 mm = w/2 (Table 2)
  N4: {body: forearm, position_m: [0.025, 0, 0]}   # radius 25 mm = w/2 (Table 2)
  N5: {body: palm, position_m: [0, 0.025, 0]}   # radius 25 mm = w/2 (Table 2)
  N6: {body: palm, position_m: [-0.025, 0, 0]}   # radius 25 mm = w/2 (Table 2)
  N7: {body: palm, position_m: [0, -0.025, 0]}   # radius 25 mm = w/2 (Table 2)
  N8: {body: palm, position_m: [0.025, 0, 0]}   # radius 25 mm = w/2 (Table 2)
  N9: {body: carpal, position_m: [0.00707107, 0.00707107, -0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N10: {body: carpal, position_m: [-0.00707107, 0.00707107, -0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N11: {body: carpal, position_m: [-0.00707107, -0.00707107, -0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N12: {body: carpal, position_m: [0.00707107, -0.00707107, -0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N13: {body: carpal, position_m: [0.00707107, 0.00707107, 0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N14: {body: carpal, position_m: [-0.00707107, 0.00707107, 0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N15: {body: carpal, position_m: [-0.00707107, -0.00707107, 0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)
  N16: {body: carpal, position_m: [0.00707107, -0.00707107, 0.0226173]}   # radius 10 mm = w_c/2 (Table 2); height identified by tools/identify_paper.py from the stiffness (-0.0034/+0.025 mm, profile)

# q1..q4: active tendons, forearm node to the palm node above it; the rest length is
# the neutral q_n and is what the motors change.  q5..q12: forearm node to the two
# lower carpal nodes 45 deg either side of it; q13..q20: palm node to the two upper
# carpal nodes likewise.  damping is for dynamics only.
# max_tension_N: NTRT's actuator stops shortening a tendon at this tension and
# pays out above it (statics.md, Tension cap); identified by tools/identify_paper.py from the limits
# (<= -15/>= +5 N, profile; NTRT's default is 10 N, assumed units).
elements:
  - {name: q1, kind: tendon, nodes: [N1, N5], stiffness_N_per_m: 507.642, rest_length_m: 0.03, tension_only: true, max_tension_N: 54.8992}   # stiffness identified by tools/identify_paper.py from the axial stiffness (-99/+0.58 N/m, profile); rest length q_n (Table 2)
  - {name: q2, kind: tendon, nodes: [N2, N6], stiffness_N_per_m: 507.642, rest_length_m: 0.03, tension_only: true, max_tension_N: 54.8992}   # stiffness identified by tools/identify_paper.py from the axial stiffness (-99/+0.58 N/m, profile); rest length q_n (Table 2)
  - {name: q3, kind: tendon, nodes: [N3, N7], stiffness_N_per_m: 507.642, rest_length_m: 0.03, tension_only: true, max_tension_N: 54.8992}   # stiffness identified by tools/identify_paper.py from the axial stiffness (-99/+0.58 N/m, profile); rest length q_n (Table 2)
  - {name: q4, kind: tendon, nodes: [N4, N8], stiffness_N_per_m: 507.642, rest_length_m: 0.03, tension_only: true, max_tension_N: 54.8992}   # stiffness identified by tools/identify_paper.py from the axial stiffness (-99/+0.58 N/m, profile); rest length q_n (Table 2)
  - {name: q5, kind: spring, nodes: [N1, N9], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q6, kind: spring, nodes: [N1, N10], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q7, kind: spring, nodes: [N2, N10], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q8, kind: spring, nodes: [N2, N11], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q9, kind: spring, nodes: [N3, N11], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q10, kind: spring, nodes: [N3, N12], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q11, kind: spring, nodes: [N4, N12], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q12, kind: spring, nodes: [N4, N9], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q13, kind: spring, nodes: [N5, N13], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q14, kind: spring, nodes: [N5, N14], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q15, kind: spring, nodes: [N6, N14], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q16, kind: spring, nodes: [N6, N15], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q17, kind: spring, nodes: [N7, N15], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q18, kind: spring, nodes: [N7, N16], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q19, kind: spring, nodes: [N8, N16], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)
  - {name: q20, kind: spring, nodes: [N8, N13], stiffness_N_per_m: 800, rest_length_m: 0.00972494, tension_only: true, damping_N_s_per_m: 10}   # S and C (Table 2); free length identified by tools/identify_paper.py from the radial stiffness (-0.22/+0.052 mm, profile)

# Body shapes for contact (statics/contact.py): Table 2's plates and carpal.
contact:
  stiffness_N_per_m: 1.0e+06   # assumed penalty: penetration = force / 1e6 N/m
  section: round   # widths are diameters
  rim_points: 24   # assumed outline sampling
  plates:
    forearm: {width_m: 0.05, thickness_m: 0.03, node_inset_m: 0.0125611, facing: 1, corner_angle_deg: 0}   # w: Table 2; h: Table 2; inset identified by tools/identify_paper.py from the limits and the ROM (-0.027/+0.041 mm, profile)
    palm: {width_m: 0.05, thickness_m: 0.03, node_inset_m: 0.0125611, facing: -1, corner_angle_deg: 0}   # w: Table 2; h: Table 2; inset identified by tools/identify_paper.py from the limits and the ROM (-0.027/+0.041 mm, profile)
  carpal: {body: carpal, width_m: 0.02, height_m: 0.06, corner_angle_deg: 45}   # w_c, h_c: Table 2

# Joint-side transmission (paper section 5.1, Fig. 11).  The motor-side units (gear
# ratio, screw lead, sign, zero offset) are per drive in motors.yaml, whose ranges
# are derived from this model's workspace (see its comment).
transmission:
  capstan_radius_m: 0.01   # assumed (not stated in the paper)
  pulley_ratio: 2   # paper 5.1, Fig. 11(b): movable pulley, nut travel d shortens each tendon by 2 d
  # A positive capstan angle shortens the first tendon and lengthens the second, so a
  # positive M1 tilts the palm positively about +x and a positive M2 about +y.
  capstans:
    M1: [q3, q1]   # paper 5.1: antagonistic pair on one capstan
    M2: [q4, q2]   # paper 5.1: antagonistic pair on one capstan
  screw:
    M3: [q1, q2, q3, q4]   # paper 5.1: positive nut travel shortens all four
  # What `wristctl calibrate fit` measures per motor: gain scales the motor's nominal
  # effect on its tendons (effective capstan radius, pulley ratio); zero_offset is the
  # joint coordinate [rad | m] at which the tendons have the rest lengths above.
  corrections:   # nominal (no calibration); a calibration overlay replaces them
    M1: {gain: 1, zero_offset_rad: 0}
    M2: {gain: 1, zero_offset_rad: 0}
    M3: {gain: 1, zero_offset_m: 0}

limits:
  min_remaining_tendon_length_m: 0.003   # paper 5.2(d): keep 3 mm so palm and forearm never touch
  tension_min_N: 0.2   # assumed: no tendon may go slack while the joint is driven
  tension_max_N: 60   # assumed: rope and printed anchors

solver:   # numerical settings (not physics)
  force_tolerance_N: 1.0e-09
  moment_tolerance_Nm: 1.0e-10
  max_iterations: 60
