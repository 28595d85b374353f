# A platform with two unpowered measuring wheels ("dead wheels") under it, one rolling along
# base_link x and one along y, and the heading from the IMU's fused yaw; the drive wheels carry
# no encoders. Units: metres, radians, seconds. Keys as in default.yaml.
name: r1
kinematics:
  model: dead_wheels       # x and y measuring wheels + IMU yaw
  wheel_radius: 0.024      # m, nominal radius of the measuring wheels (48 mm omni wheels)
  ticks_per_rev: 2000      # encoder ticks per measuring-wheel revolution
  x_wheel: [0.0, 0.15]     # m, (x, y) in base_link of the wheel that rolls along x
  y_wheel: [-0.12, 0.0]    # m, (x, y) in base_link of the wheel that rolls along y
noise:                     # what the estimator assumes when a measurement carries no sigma
  odom:                    # sigma of one increment: sqrt(floor² + per_sqrt_m²·|d| + per_sqrt_rad²·|dyaw|)
    floor: [0.0001, 0.0001, 0.0001]   # m, m, rad
    per_sqrt_m: [0.005, 0.005, 0.01]  # m/√m, m/√m, rad/√m (the yaw is the IMU's)
    per_sqrt_rad: 0.03                # rad/√rad (yaw only)
  imu_yaw:                 # sigma of a yaw increment over dt: sqrt(white² + random_walk²·dt)
    white: 0.0001          # rad
    random_walk: 0.003     # rad/√s
  fix:
    sigma: [0.05, 0.05, 0.05]   # x, y (m), yaw (rad) of a fix that carries no covariance
camera:
  rate: 10                 # Hz
  intrinsics: {fx: 600.0, fy: 600.0, cx: 320.0, cy: 240.0, dist: [0, 0, 0, 0, 0], width: 640, height: 480}
  T_base_camera:           # camera body frame (x along the optical axis, y left, z up) in base_link
    xyz: [0.15, 0.10, 0.30]
    rpy: [0.0, 0.0, 0.785398]   # looking 45° to the left of forward
