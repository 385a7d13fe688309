"""The robot's shapes, below everything that calibrates, simulates, logs or drives it.

- :mod:`floorcal.robot.calibration`: the wheel parameters of a floor, the pose of a
  laser, a calibration of both, and the reading of calibration.json's shape;
- :mod:`floorcal.robot.kinematics`: the differential drive (the paper's eqs 3-5) in
  plain numpy, its inverse, and which floor every wheel interval is on;
- :mod:`floorcal.robot.integrator`: the same equations compiled (numba), the one
  integrator of the calibration, the reports and the floor-aware odometry.

Nothing here imports another floorcal package but :mod:`floorcal.errors`.
"""
