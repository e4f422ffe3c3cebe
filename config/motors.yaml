# wristctl drives: three ODrives (CANSimple, firmware 0.6) on one 1 Mbit/s bus.
#
# Joint units: rad at the capstan (M1, M2), m of nut travel (M3).  Motor turns on the
# wire:  turns = sign * joint * turns_per_joint_unit + zero_offset_turns, with
# turns_per_joint_unit = gear_ratio / (2 pi) for a capstan and 1 / lead_m_per_rev for
# the screw (docs/canbus.md).  SI units throughout; every key carries its unit.
# YAML 1.1 (PyYAML) reads 2.0e4 as a string: write 20000.0 or 2.0e+4.
#
# Ranges, derived from the workspace of the default wrist.yaml (the identified Table 2
# model; `wristctl workspace --no-motor-limits`): the mechanism's own limits (body
# contact, minimum tension, 3 mm of tendon) bind before the motors do.  The largest
# capstan angle on that boundary is 157 deg (tilt 45 deg about x at 120 N/m, where the
# range of motion is widest); +-170 deg leaves 13 deg of margin (2.2 mm of tendon).
# The screw spans the zero-tilt stiffness range, -8.8 mm (25 N/m, minimum tension) to
# +12.0 mm (1625 N/m, palm-forearm contact), with 1.2 and 1.0 mm of margin; at +13 mm
# the tendons keep 30 - 2 x 13 = 4 mm of rest length.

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
    position_limits_rad: [-2.967059728, 2.967059728]   # +-170 deg: see "Ranges" below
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
    position_limits_rad: [-2.967059728, 2.967059728]    # +-170 deg, as M1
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
    position_limits_m: [-0.010, 0.013]   # see "Ranges" above
    velocity_limit_m_s: 0.02     # 10 rev/s at the motor
    current_limit_A: 10.0
    feedback_timeout_s: 0.1
    watchdog_timeout_s: 0.2      # as set on the drive (axis.config.watchdog_timeout); 0 = none
    cyclic_rates_hz: {heartbeat: 10.0, encoder_estimates: 200.0, iq: 50.0, torques: 0.0, error: 0.0}
