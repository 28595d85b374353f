# The default scenario: a ~210 m loop through three aisles of the simulated warehouse,
# markers every 2.5 m on the shelf faces, camera looking 45° left of forward.
name: warehouse_loop
description: Serpentine loop through three aisles and back along the perimeter, markers every 2.5 m.
map: warehouse
robot: default
duration: 300          # s of simulated time
seed: 1
start: [0.0, 0.0, 0.0] # x, y, yaw of the robot at t = 0
initial_known: true    # write the start pose into the log header (a docked robot knows it)
rates: {odom: 100, imu: 100, camera: 10}
path:
  waypoints: [[0, 0], [40, 0], [42.5, 0], [42.5, 4], [40, 4], [0, 4], [-2.5, 4], [-2.5, 8], [0, 8],
              [40, 8], [43.5, 8], [43.5, 12], [-3.5, 12], [-3.5, 0]]
  loop: true
  speed: 1.0           # m/s cruising
  max_yaw_rate: 0.8    # rad/s
  max_accel: 0.5       # m/s²
  lookahead: 0.8       # m, pure pursuit
encoders:              # how the simulated wheels differ from the robot file's nominal geometry
  radius_error: [0.002, -0.001]   # fraction, left and right
  wheel_base_error: 0.01          # fraction
  noise: 0.001                    # m of wheel travel per √m
imu:
  offset: 0.5          # rad, constant heading offset of the IMU to the map
  white: 0.0005        # rad
  bias_rate: 0.0005    # rad/s heading drift
  bias_walk: 0.001     # rad/√s random walk of the bias
camera:
  max_range: 5.0       # m
  max_view_deg: 60     # beyond this angle between the marker's normal and the line of sight, no fix
  min_px: 20           # marker narrower than this in the image: no fix
  latency: 0.05        # s from exposure to the fix being published
  range_sigma: [0.002, 0.003]     # (a + b·r²)/cos(view), m
  bearing_sigma: 0.001            # rad
  orient_sigma: [0.004, 0.006]    # a + b·r, rad
  outlier_rate: 0.0
