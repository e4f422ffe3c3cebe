# wristctl controller: loop timing, trajectory limits and safety thresholds.
# SI units (rad, m, s); every key carries its unit.  PyYAML reads 2.0e4 as a string:
# write 20000.0 or 2.0e+4.

loop:
  # 500 Hz keeps three ODrive axes at ~40 % of a 1 Mbit/s bus with worst-case stuffing
  # (3 Set_Input_Pos per cycle plus the drives' cyclic feedback; README bus-load table).
  rate_hz: 500.0
  max_consecutive_misses: 20   # missed deadlines in a row -> FAULT
  max_stall_s: 0.1             # one wake-up this late -> FAULT (half the drives' watchdog);
                               # a shorter stall skips the cycles it missed
  spin_s: 0.0002               # busy-wait window before each deadline (real time)
  enable_timeout_s: 1.0

# Ruckig limits per motor axis, joint units (rad at the capstan, m of nut travel).
trajectory:
  synchronization: phase
  motors:
    M1: {max_velocity: 2.0, max_acceleration: 10.0, max_jerk: 100.0}
    M2: {max_velocity: 2.0, max_acceleration: 10.0, max_jerk: 100.0}
    M3: {max_velocity: 0.004, max_acceleration: 0.02, max_jerk: 0.2}
  # Task-space limits for task scenes: tilt rotation vector (rad) and radial stiffness.
  task:
    tilt: {max_velocity: 0.5, max_acceleration: 2.5, max_jerk: 25.0}
    stiffness: {max_velocity: 1000.0, max_acceleration: 4000.0, max_jerk: 40000.0}

safety:
  # Commanded minus measured joint position beyond this -> FAULT.
  following_error: {M1: 0.15, M2: 0.15, M3: 0.0015}
  # Controlled stop: decelerate with these limits (velocity interface), hold, disable.
  stop:
    max_acceleration: {M1: 20.0, M2: 20.0, M3: 0.04}
    max_jerk: {M1: 400.0, M2: 400.0, M3: 0.8}
    hold_s: 0.2
  # The statics-backed tension predictor re-linearises when the commanded tendon rest
  # lengths move further than this from the nearest linearisation point.
  tension_model_radius_m: 0.0003

recording:
  # The tick copies its row into a ring; a writer thread formats and writes it.
  flush_rows: 2048         # rows waiting that wake the writer before its interval
  flush_interval_s: 0.5    # the longest time between two writes (a kill loses at most this)
  buffer_rows: 32768       # rows the tick may be ahead of the writer before rows are lost
