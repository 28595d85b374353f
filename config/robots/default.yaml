# The default robot: a differential-drive base with a forward-left camera.
# Units: metres, radians, seconds. Every key is optional; these are the defaults.
name: r1
kinematics:
  model: diff_drive        # two driven wheels with encoders
  wheel_radius: 0.05       # m, nominal
  wheel_base: 0.40         # m, distance between the wheel contact points
  ticks_per_rev: 4096      # encoder ticks per wheel revolution
noise:                     # what the estimator assumes when a measurement carries no sigma.
  # odom: fitted by `vitagloc calibrate noise --horizons 1,3,10` to the long-corridor scenarios'
  # realistic wheels (seed 2, 2.5 m and 10 m spacing; evaluated on seed 1): the window NEES is
  # 3 on straights and in turns. A real robot needs its own: run the same command on its logs.
  odom:                    # sigma of one increment, see docs/config.md
    floor: [0.0001, 0.0001, 0.0001]   # m, m, rad
    per_sqrt_m: [0.0025, 0.0025, 0.013]  # m/√m, m/√m, rad/√m: growth with the distance
    per_sqrt_rad: 0.106               # rad/√rad: yaw's growth with the turn
    per_sqrt_rad_xy: 0.020            # m/√rad: position's growth with the turn
    turn_deadband: 0.2                # rad/s: turning slower than this is not a turn (noise)
    heading_jump: 0.05                # rad: sigma of a sudden heading error the encoders miss
                                      # (0: off; docs/graph.md, "A heading jump")
    heading_drift: 0.01               # rad/m: widens that jump's sigma with the distance since
                                      # the last fix that passed (wheels of different size)
  imu_yaw:                 # sigma of a yaw increment over dt that turned θ:
                           # sqrt(white² + random_walk²·dt + per_sqrt_rad²·|θ|)
    white: 0.0001          # rad
    random_walk: 0.0015    # rad/√s
    absolute: 0.05         # rad: error of the chip's absolute heading (--imu-mode absolute)
    per_sqrt_rad: 0.008    # rad/√rad: growth with the turn (chosen for an honest online NEES
                           # in turns; docs/graph.md, "The IMU's noise in turns")
    bias_walk: 0.0001      # rad/s/√s: how fast the gyro's bias wanders (`vitagloc survey`'s
                           # bias windows; docs/survey.md, "The IMU's noise model")
  fix:
    sigma: [0.05, 0.05, 0.05]   # x, y (m), yaw (rad) of a fix that carries no covariance
camera:
  rate: 10                 # Hz
  intrinsics: {fx: 600.0, fy: 600.0, cx: 320.0, cy: 240.0, dist: [0, 0, 0, 0, 0], width: 640, height: 480}
  # Pose of the camera body frame (x along the optical axis, y left, z up) in base_link;
  # the OpenCV optical frame follows from it. `matrix: 4×4` gives the optical frame directly.
  T_base_camera:
    xyz: [0.15, 0.10, 0.30]
    rpy: [0.0, 0.0, 0.785398]   # looking 45° to the left of forward
