# Error budget of `vitagloc bench survey` (docs/survey.md): the default robot with an IMU noise
# model that trusts the chip almost fully (20 µrad/√s of angle random walk, a bias that barely
# wanders), for the scenarios whose IMU is perfect (ideal_sensors*.yaml). Only the survey reads
# it (`--robot-config`); drive B is localised with the scenario's robot file. Every other key
# is the default robot's.
name: r1
noise:
  imu_yaw:
    white: 0.00001         # rad
    random_walk: 0.00002   # rad/√s
    bias_walk: 0.0000001   # rad/s/√s
