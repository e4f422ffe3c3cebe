# Paper 5.2(e) and Figure 12: the prototype mounted horizontally with a weight hung on
# the palm, waving about y while the stiffness rises; the sag (palm-centre drift along
# gravity) falls as the joint stiffens.  As on the rig: the motors are commanded
# directly, M3 is held fixed during every wave and between waves shortens q1..q4 by
# the paper's 4.2 mm (2.1 mm of nut travel, pulley ratio 2), M1 stays at zero (the
# small roll that the sideways load causes is left in, as on the prototype: about 2.5 deg
# with the default wrist.yaml).  The wave amplitudes (M2 at 37.5, 25, 15 deg: about 9.5,
# 6 and 3.5 deg of tilt about y with the default wrist.yaml, statics) stay well inside
# the +-170 deg capstan range and the contact-free workspace, and fall with the
# stiffness as the paper's do; the palm centre sags 12.0, 9.3 and 7.1 mm at the three
# screw positions (9.5 mm of self-weight sag in the paper without the 100 g).  The
# load exists in the simulated plant and in the model the controller uses; gravity
# points along -y of the forearm frame.
name: loaded-wave
description: horizontal mount, 100 g hung on the palm, waves about y, M3 steps 4.2 mm between
space: motor
moves: [M2, M3]
stiffness_changes: true
mount: {gravity_m_s2: [0.0, -9.81, 0.0]}
load: {mass_kg: 0.1, point_m: [0.0, 0.0, 0.015]}
waypoints:
  - {m1_deg: 0.0, m2_deg: 0.0, m3_mm: 0.0, dwell_s: 1.0}
  - {m2_deg: 37.5, dwell_s: 0.5}
  - {m2_deg: -37.5, dwell_s: 0.5}
  - {m2_deg: 0.0, dwell_s: 0.5}
  - {m3_mm: 2.1, dwell_s: 1.0}
  - {m2_deg: 25.0, dwell_s: 0.5}
  - {m2_deg: -25.0, dwell_s: 0.5}
  - {m2_deg: 0.0, dwell_s: 0.5}
  - {m3_mm: 4.2, dwell_s: 1.0}
  - {m2_deg: 15.0, dwell_s: 0.5}
  - {m2_deg: -15.0, dwell_s: 0.5}
  - {m2_deg: 0.0, dwell_s: 0.5}
  - {m3_mm: 0.0, dwell_s: 1.0}
