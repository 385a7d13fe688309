# Mines ParisTech rover of the BreezySLAM example logs (exp1.dat, exp2.dat), one URG-04LX.
# Nominal values (BreezySLAM examples/mines.py): wheel radius 77 mm, axle B = 0.33 m,
# laser 145 mm ahead of the axle centre, no yaw. Bounds wide enough for a robot that is
# not known better: radii 70-85 mm, B 0.303-0.357 m (l = 1/B), laser x 0.10-0.19 m,
# y +-3 cm, yaw +-0.06 rad. No floors section: the logs have no /floor/class, so they are
# one region "default".
#
# The rover's program read the encoders and the laser in one loop and wrote them on one
# line with one stamp, so nothing says when in its 100 ms turn the scan was measured:
# the laser's time offset is calibrated (-0.3 to +0.1 s; both logs find -0.155 s). The
# drives are long (44 m) beside long walls, where crispness and I(m) prefer a shrunken
# odometry: the objective is thinness (docs/calibration.md, "Long drives"). Its optimum on
# these drives has more than one peak (2 of 5 seeds end on another one), so three
# restarts: the best is kept and their spread joins the jackknife's.
odometry:
  left_radius: [0.070, 0.085]           # m
  right_radius: [0.070, 0.085]          # m
  inv_separation: [2.801120, 3.300330]  # 1/m: B from 0.357 to 0.303 m
lasers:                                 # keyed by LaserScan header.frame_id
  laser: {x: [0.10, 0.19], y: [-0.03, 0.03], yaw: [-0.06, 0.06], time_offset: [-0.3, 0.1]}
nominal:
  odometry: {left_radius: 0.077, right_radius: 0.077, inv_separation: 3.030303}
  lasers:
    laser: {x: 0.145, y: 0.0, yaw: 0.0, time_offset: 0.0}
calibration:
  objective: thinness
  restarts: 3
