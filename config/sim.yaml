# wristctl virtual wrist: drive models, motion capture and plant solver settings.
#
# Used by wristctl.sim (the emulated drives and the plant behind them) and by
# `wristctl sim`.  The mechanism itself (geometry, stiffness) comes from wrist.yaml plus
# an optional --plant overlay; the drives' addresses and transmissions from motors.yaml.
# SI units throughout; every key carries its unit.  Motor-side quantities are in the
# drive's units: turns [rev], rev/s, N*m at the motor, A.
# YAML 1.1 (PyYAML) reads 2.0e4 as a string: write 20000.0 or 2.0e+4.

odrive:
  # Cascaded position -> velocity -> current loop, as the ODrive firmware runs it.
  position_bandwidth_rad_s: 40.0        # = pos_gain [(rev/s)/rev]
  velocity_bandwidth_rad_s: 300.0       # vel_gain = this * 2 pi * rotor inertia
  velocity_integrator_bandwidth_rad_s: 30.0  # vel_integrator_gain = this * vel_gain
  rotor_inertia_kg_m2: 1.0e-4           # rotor plus capstan / screw, at the motor (assumption)
  torque_constant_Nm_per_A: 0.083       # 8.27 / Kv with Kv = 100 rpm/V (assumption)
  viscous_friction_Nm_per_rev_s: 0.0005 # in closed loop
  coulomb_friction_Nm: 0.02             # decelerates a disarmed rotor; static friction then holds it
  velocity_limit_rev_s: 20.0            # until the host sends Set_Limits
  current_limit_A: 10.0                 # until the host sends Set_Limits
  overspeed_tolerance: 1.2              # |vel| > this * limit trips VELOCITY_LIMIT_VIOLATION (0 = off)
  # The watchdog as the firmware ships it: off.  A client enables it over SDO
  # (axis0.config.watchdog_timeout, axis0.config.enable_watchdog); wristctl's driver does.
  enable_watchdog: false
  watchdog_timeout_s: 0.0               # closed loop disarms after this long without a frame (0 = off)
  encoder: incremental                  # incremental: reads 0 after a reboot; absolute: keeps position
  boot_time_s: 0.5                      # silent after a reboot for this long
  calibration_time_s: 1.0               # duration of a requested calibration procedure
  trap_traj_velocity_rev_s: 5.0         # TRAP_TRAJ input mode: cruise velocity
  trap_traj_acceleration_rev_s2: 20.0   # TRAP_TRAJ input mode: acceleration and deceleration
  max_step_s: 0.001                     # integration sub-step of the motor model (stable to 6 ms)
  # Power stage and heating (Get_Bus_Voltage_Current, Get_Powers, Get_Temperature).
  bus_voltage_V: 24.0
  phase_resistance_ohm: 0.1             # copper loss 1.5 * R * Iq^2 (assumption)
  ambient_temperature_C: 25.0
  motor_thermal_resistance_K_per_W: 2.0 # steady-state rise per watt of loss (assumption)
  fet_thermal_resistance_K_per_W: 1.0   # (assumption)
  thermal_time_constant_s: 60.0
  # Identity (Get_Version, Address): hardware 0.0.0 marks a virtual board.
  firmware_version: [0, 6, 10]
  hardware_version: [0, 0, 0]
  serial_number_base: 95894870851584    # serial number = this + node id (0x57C700000000)

mit:
  rotor_inertia_kg_m2: 5.0e-4           # at the motor output (assumption)
  viscous_friction_Nm_per_rad_s: 0.001
  timeout_s: 0.0                        # DAMIAO-style CAN timeout: disables the motor (0 = off)
  max_step_s: 0.0005

plant:
  # The equilibrium is re-solved only when a tendon rest length has changed by more
  # than this since the last solve, or when a motion-capture sample is due.
  recompute_threshold_m: 1.0e-6
  # A due pose sample re-solves if anything moved more than this (numerical creep of
  # a settling servo below it cannot change what motion capture sees).
  pose_threshold_m: 1.0e-9
  # Load torques on the drives are refreshed at most this often while the wrist moves
  # (pose samples are always solved): a solve costs ~0.5 ms and the tendon load
  # changes slowly against a 40 rad/s position loop.
  min_solve_interval_s: 0.01

mocap:
  rate_hz: 60.0                         # the paper's motion-capture system
  latency_s: 0.0                        # capture -> available
  position_noise_std_m: 0.0             # per axis, Gaussian
  orientation_noise_std_rad: 0.0        # per axis of a small rotation vector, Gaussian
  seed: 0

# The virtual prototype (wristctl.sim.prototype): rig physics the controller's model
# does not have.  Every effect is off at zero; config/plants/prototype.yaml
# (`--plant prototype`) is the preset that shows the paper's prototype observations.
rig:
  frame_compliance:
    # The printed frame deflects under tension, lengthening each tendon's effective rest
    # length by (tendon_fraction * T_t + shared_fraction * sum T) / k_t, with k_t the
    # tendon's stiffness: fractions [1] of the tendon's own compliance 1/k_t.
    tendon_fraction: 0.0
    shared_fraction: 0.0
  friction:
    # Capstan equation over the guides and pulleys: the palm-side rest length sticks
    # while capstan- and palm-side tensions differ by less than the factor e^(mu phi).
    coefficient: 0.0              # mu [1]
    wrap_angle_rad: 0.0           # phi: total wrap of each tendon over guides and pulleys [rad]
    segment_stiffness_ratio: 1.0  # capstan-side segment stiffness / tendon stiffness [1]
  scatter:
    spring_stiffness_fraction: 0.0  # std of each spring's stiffness / nominal [1]
    tendon_stiffness_fraction: 0.0  # std of each tendon's stiffness / nominal [1]
    node_position_std_m: 0.0        # std of each palm / forearm node position, per axis [m]
    gain_fraction: 0.0              # std of each motor's transmission gain / nominal [1]
    capstan_zero_std_rad: 0.0       # std of M1/M2's zero (encoder 0 at power-on vs neutral) [rad]
    screw_zero_std_m: 0.0           # std of M3's zero [m of nut travel]
    seed: 0

# What the drives' sensors do to the feedback they report (wristctl.sim.sensors).
sensors:
  encoder_counts_per_rev: 0       # reported position in whole counts of 1/this rev (0 = exact)
  iq_noise_std_A: 0.0             # Gaussian noise on the reported measured Iq [A]
  seed: 0
