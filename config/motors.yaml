# wristctl drives: three ODrives (CANSimple, firmware 0.6) on one 1 Mbit/s bus.
#
# Joint units: rad at the capstan (M1, M2), m of nut travel (M3).  Motor turns on the
# wire:  turns = sign * joint * turns_per_joint_unit + zero_offset_turns, with
# turns_per_joint_unit = gear_ratio / (2 pi) for a capstan and 1 / lead_m_per_rev for
# the screw (docs/canbus.md).  SI units throughout; every key carries its unit.
# YAML 1.1 (PyYAML) reads 2.0e4 as a string: write 20000.0 or 2.0e+4.
#
# Ranges, derived from the workspace of the default wrist.yaml (the identified Table 2
# model; `wristctl workspace` without motor limits): the mechanism's own limits (body
# contact, minimum tension, 3 mm of tendon) bind before the motors do.  The largest
# capstan angle on that boundary is 89 deg (tilt about x at 250 N/m, where the range
# of motion is widest: 31 deg); +-100 deg leaves 11 deg of margin (1.9 mm of tendon).
# The screw spans the zero-tilt stiffness range, -4.8 mm (183 N/m, minimum tension)
# to +9.9 mm (684 N/m, palm-forearm contact), with 1.2 and 2.1 mm of margin; at
# +12 mm the tendons keep 30 - 2 x 12 = 6 mm of rest length.

bus:
  bitrate_bit_s: 1000000
  max_bus_load: 0.8        # the driver refuses to stream above this fraction
  send_attempts: 3         # tries per frame before a CommunicationError
  send_timeout_s: 0.001    # bound on each wait for transmit-buffer space

enable:
  timeout_s: 1.0           # wait for the heartbeats that confirm closed loop
  control_mode: POSITION_CONTROL
  input_mode: PASSTHROUGH  # the host streams interpolated setpoints (Ruckig)

motors:
  # M1: capstan carrying q1 / q3 (tilt about x).  Direct drive (assumption).
  - name: M1
    protocol: odrive
    node_id: 1
    transmission: capstan
    gear_ratio: 1.0
    sign: 1
    zero_offset_turns: 0.0
    position_limits_rad: [-1.745329252, 1.745329252]   # +-100 deg: see "Ranges" below
    velocity_limit_rad_s: 12.0
    current_limit_A: 10.0
    feedback_timeout_s: 0.1
    watchdog_timeout_s: 0.2      # as set on the drive (axis.config.watchdog_timeout); 0 = none
    cyclic_rates_hz: {heartbeat: 10.0, encoder_estimates: 200.0, iq: 50.0, torques: 0.0, error: 0.0}
  # M2: capstan carrying q2 / q4 (tilt about y).
  - name: M2
    protocol: odrive
    node_id: 2
    transmission: capstan
    gear_ratio: 1.0
    sign: 1
    zero_offset_turns: 0.0
    position_limits_rad: [-1.745329252, 1.745329252]    # +-100 deg, as M1
    velocity_limit_rad_s: 12.0
    current_limit_A: 10.0
    feedback_timeout_s: 0.1
    watchdog_timeout_s: 0.2      # as set on the drive (axis.config.watchdog_timeout); 0 = none
    cyclic_rates_hz: {heartbeat: 10.0, encoder_estimates: 200.0, iq: 50.0, torques: 0.0, error: 0.0}
  # M3: screw, lead 2 mm/rev; positive nut travel shortens all four tendons.
  - name: M3
    protocol: odrive
    node_id: 3
    transmission: screw
    lead_m_per_rev: 0.002
    sign: 1
    zero_offset_turns: 0.0
    position_limits_m: [-0.006, 0.012]   # see "Ranges" above
    velocity_limit_m_s: 0.02     # 10 rev/s at the motor
    current_limit_A: 10.0
    feedback_timeout_s: 0.1
    watchdog_timeout_s: 0.2      # as set on the drive (axis.config.watchdog_timeout); 0 = none
    cyclic_rates_hz: {heartbeat: 10.0, encoder_estimates: 200.0, iq: 50.0, torques: 0.0, error: 0.0}
