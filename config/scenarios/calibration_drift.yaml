# Online calibration: the robot file is off in all three things `--online-calibration`
# estimates. Both wheels are 2 % larger than the robot file says (the odometry counts 2 % short),
# the gyro reads 0.5 °/s too much with no magnetometer to pull it back (a game rotation vector,
# as steel racks make people switch the magnetometer off), and the camera is turned 2° about
# base_link z from its configured yaw. The rest as the default loop (slip, noise, clock offsets).
base: warehouse_loop
name: calibration_drift
description: The default loop with 2 % wheel scale, 0.5 °/s gyro bias and the camera 2° off.
encoders:
  radius_error: [0.02, 0.02]    # fraction: true radius 2 % above the robot file's
imu:
  gyro_bias: 0.0087266          # rad/s (0.5 °/s)
  bias_walk: 0.0                # held constant, so that the test knows the truth (the
                                # estimator still lets it walk)
  mag_tau: 0                    # no magnetometer: the bias is all in the heading increments
camera:
  mount_yaw: 0.0349066          # rad (2°)
