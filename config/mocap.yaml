# wristctl motion capture of the real rig (`--mocap SYSTEM[:HOST]`, libmotioncapture).
#
# The capture system tracks two rigid bodies, one on the forearm and one on the palm.
# Each `offset_*` places the frame of the README's Conventions in its tracked body:
# the README frame's origin in the body's coordinates [m] and its orientation in the
# body (unit quaternion, w x y z).  Identity offsets mean the bodies were defined in
# the capture software with their pivot and axes on the README frames: the forearm
# body at the centre of the forearm's tendon-node plane, z along the joint axis
# (forearm -> palm); the palm body at the centre of the palm's tendon-node plane.
# SI units throughout.
mocap:
  forearm:
    body: forearm                         # rigid-body name in the capture software
    offset_position_m: [0.0, 0.0, 0.0]
    offset_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]
  palm:
    body: palm
    offset_position_m: [0.0, 0.0, 0.0]
    offset_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]
  # The paper's system runs at 60 frames/s; below this `wristctl pose` reports that the
  # controller will lack poses (the calibration averages several per dwell).
  min_rate_hz: 30.0
  # No frame for this long is a frozen stream (reported and counted) [s].
  frozen_after_s: 0.2
  # A palm pose outside these is physically impossible for the wrist: reported,
  # counted and never used (a body swapped, mislabelled or badly defined).
  bounds:
    max_offset_m: 0.1                     # palm origin from the forearm origin
    max_tilt_deg: 60.0                    # palm tilt (swing angle); the joint reaches ~35
