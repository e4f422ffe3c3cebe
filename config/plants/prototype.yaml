# The virtual prototype (`--plant prototype`): the paper's rig rather than its model.
# An overlay on sim.yaml (wristctl.sim.prototype, wristctl.sim.sensors), relative to
# whatever wrist.yaml says, so it carries over when the model changes.  The numbers
# are chosen to show the prototype-against-simulation observations of section 5.2
# qualitatively (README "The virtual prototype"), not identified from a rig.
rig:
  frame_compliance:
    # Printed PLA frame, guides and pulley carriage: a guide deflects by 15 % of its
    # tendon's own stretch, and the shared frame by 4 % per tendon's worth of tension.
    tendon_fraction: 0.15
    shared_fraction: 0.04
  friction:
    coefficient: 0.15             # braided rope on printed guides (0.1 .. 0.25)
    wrap_angle_rad: 1.5708        # a quarter turn through the guide hole and over the pulley
    segment_stiffness_ratio: 30.0 # the short capstan-side rope, against the tendon whose stiffness lumps the frame
  scatter:
    spring_stiffness_fraction: 0.08  # stock extension springs: rate tolerance +-10 .. 15 %
    tendon_stiffness_fraction: 0.03
    node_position_std_m: 0.0005      # FDM parts, and ring joints that slide: +-0.5 mm
    gain_fraction: 0.03              # rope wound on a 10 mm capstan adds its radius: a few %
    capstan_zero_std_rad: 0.035      # incremental encoders read 0 wherever power-on finds them: 2 deg
    screw_zero_std_m: 0.0003         # hand-tensioned tendons: the nut's neutral within 0.3 mm
    seed: 15
sensors:
  encoder_counts_per_rev: 8192    # a 2048-line incremental encoder (x4), as on ODrive kits
  iq_noise_std_A: 0.02            # current-sense noise of a hobby drive, per reported sample
  seed: 15
mocap:
  latency_s: 0.01                 # optical capture to pose: about a frame's processing
  position_noise_std_m: 1.0e-5    # the paper's quoted 0.01 mm
  orientation_noise_std_rad: 2.0e-4  # 0.01 mm over a 50 mm marker baseline
  seed: 15
