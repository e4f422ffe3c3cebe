# wristctl calibration: homing (`calibrate zero`), the excitation sweep
# (`calibrate sweep`) and the identification (`calibrate fit`).
# SI units throughout; every key carries its unit.  Joint units: rad at the capstan
# (M1, M2), m of nut travel (M3).  YAML 1.1 (PyYAML) reads 2.0e4 as a string.

zero:
  # Homing (`calibrate zero`): every move is a closed-loop position ramp, streamed at
  # rate_hz; nothing spins freely.  Each landmark is found on the rig and in the
  # statics model; offset = measured landmark - (model landmark - model zero).
  rate_hz: 100.0                  # setpoint stream rate (the drives' watchdog wants a frame every 0.2 s)
  speed_rad_s: 0.2                # capstan ramp speed (11 deg/s)
  speed_m_s: 0.002                # screw ramp speed (1 motor rev/s; faster ramps add torque ripple)
  settle_s: 0.3                   # wait after each move before averaging Iq / the pose (0.15 s biases M3 by 12 um)
  average_s: 0.05                 # then average Iq / the pose over this window
  step_m: 0.0001                  # M3 advance step through the take-up point (0.1 mm)
  backoff_margin_m: 0.0005        # M3 backs off this far past the predicted take-up (and steps back by it)
  step_rad: 0.005                 # capstans: a measured slope needs a move of at least this (0.29 deg)
  max_travel_rad: 0.35            # capstan search window either side of the start (20 deg)
  max_travel_m: 0.012             # screw search window from the start (the default wrist.yaml goes slack at -10.0 mm)
  max_current_A: 6.0              # any |Iq| above this aborts the procedure
  take_up_current_A: 0.02         # M3 |Iq| landmark: tendons at about 0.65 N each, 6.6 mm below neutral (neutral: 0.084 A, wrist.yaml)
  balance_tolerance_A: 0.0003     # M1/M2 balanced below this |Iq| (slope ~0.4 A/rad at neutral: 0.04 deg)
  tilt_tolerance_rad: 0.0002      # M1/M2 with a pose source: zero tilt within this (0.03 deg of capstan)
  max_friction_band_rad: 0.035    # friction holds the secant's bracket open: measure the band, centre on its middle; wider than this (2 deg) fails
  max_centring_steps: 20          # moves the capstan centring may take (the secant, and the band's two crossings)
  # Controlled stop (the controller's): brake to rest within the ramp speeds and these
  # limits, hold at rest for hold_s, then disable.  The controller's safety.stop values.
  stop_acceleration_rad_s2: 20.0
  stop_acceleration_m_s2: 0.04
  stop_jerk_rad_s3: 400.0
  stop_jerk_m_s3: 0.8
  hold_s: 0.2
  # The controller's timing rules at rate_hz: one wake-up later than max_stall_s, or
  # max_consecutive_misses missed cycles in a row (0.1 s at 100 Hz), is a fault.
  max_stall_s: 0.1
  max_consecutive_misses: 10
  torque_constant_Nm_per_A: 0.083 # the drives' motors (Iq -> motor torque), for the model's take-up point

sweep:
  # A grid of capstan angles at each stiffness level (screw travel), each held for a
  # dwell.  Corners are shrunk until the nominal model keeps every limit with margin.
  m3_levels_m: [-0.002, 0.002, 0.006]
  capstan_amplitude_rad: 1.9      # 109 deg; the grid is {-1, -0.5, 0, 0.5, 1} x this; spans the
                                  # +-30 deg of tilt the scenes use (a fit extrapolates poorly)
  grid_points: 5                  # per capstan axis (odd, so that the centre is measured)
  tension_margin: 0.8             # corners keep tensions within this fraction of the window
  dwell_s: 1.0
  settle_fraction: 0.5            # the fit uses the last half of each dwell

fit:
  min_dwells: 8
  min_pose_samples_per_dwell: 5
  max_clock_mismatch_s: 0.5       # telemetry and mocap must overlap to within this
  orientation_weight_per_deg: 1.0 # residual weights: 1 deg of tilt counts as
  position_weight_per_mm: 1.0     # 1 mm of palm position
  identifiability_threshold: 0.01 # a parameter whose Jacobian column lies within this sine (0.6 deg) of the earlier ones is held
  max_relative_uncertainty: 0.5   # a parameter known worse than this is reported as unidentifiable
  tilt_correction: true           # also fit what the model still gets wrong about the tilt (docs/calibration.md)
