# calibration_drift made harder, for held-out checks of online calibration: the same three
# calibration errors, with the gyro bias wandering (a random walk), the driven wheels slipping
# at random in turns and accelerations, skidding now and then, the base sliding in turns, and
# the camera giving outliers, misread ids, flipped ambiguous views and late fixes.
base: calibration_drift
name: calibration_drift_hard
description: calibration_drift with bias walk, random slip, skids, slide and camera outliers.
encoders:
  slip_sigma: [0.01, 0.01]      # random slip: fraction per rad/s of turn, per m/s²
  skid_rate: 0.01               # a skid every 100 m of wheel travel
  skid_size: 0.02               # m
  slide: 0.01                   # m/√rad
imu:
  bias_walk: 0.00002            # rad/s/√s: the bias wanders (0.02 °/s in five minutes)
camera:
  outlier_rate: 0.01
  misid_rate: 0.005
  flip_rate: 0.1
  latency_jitter: 0.01
