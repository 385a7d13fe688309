# Mines ParisTech rover of the BreezySLAM example logs (exp1.dat, exp2.dat), one URG-04LX.
# Nominal values (BreezySLAM examples/mines.py): wheel radius 77 mm, axle B = 0.33 m,
# laser 145 mm ahead of the axle centre, no yaw. Bounds wide enough for a robot that is
# not known better: radii 70-85 mm, B 0.303-0.357 m (l = 1/B), laser x 0.10-0.19 m,
# y +-3 cm, yaw +-0.06 rad. No floors section: the logs have no /floor/class, so they are
# one region "default". Only what the robot is: the default preset finds the laser's time
# offset (about -0.155 s on both logs) and chooses the objective on its own.
odometry:
  left_radius: [0.070, 0.085]           # m
  right_radius: [0.070, 0.085]          # m
  inv_separation: [2.801120, 3.300330]  # 1/m: B from 0.357 to 0.303 m
lasers:                                 # keyed by LaserScan header.frame_id
  laser: {x: [0.10, 0.19], y: [-0.03, 0.03], yaw: [-0.06, 0.06]}
nominal:
  odometry: {left_radius: 0.077, right_radius: 0.077, inv_separation: 3.030303}
  lasers:
    laser: {x: 0.145, y: 0.0, yaw: 0.0}
