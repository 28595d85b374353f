# The corridor test path: out and back along a 22 m corridor with markers on both walls, on the
# dead-wheel platform (x and y measuring wheels + IMU yaw). Keys not given are warehouse_loop's.
base: warehouse_loop
name: corridor
description: Out and back along a 22 m corridor, markers every 2 m on both walls, dead-wheel odometry.
map: corridor
robot: deadwheel       # config/robots/deadwheel.yaml: dead-wheel kinematics
duration: 120
start: [2.0, 0.0, 0.0]
path:
  waypoints: [[2, 0], [20, 0]]    # a closed loop of two points: there and back, turning at each end
  speed: 0.8
encoders:
  radius_error: [0.003, -0.002]   # x wheel, y wheel
  misalignment: [0.005, -0.004]   # rad, measuring wheels mounted slightly askew
