# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with the IMU chip's
# magnetometer off (a game rotation vector: the gyro alone, as a BNO055 in IMU mode or an
# ICM-20948's DMP reports it), so its heading carries no pull of the steel racks; white
# noise, quantisation, gyro bias, bias walk, scale error and clock offsets are as the default's.
base: warehouse_loop
name: survey_budget_no_magnetometer
description: The default loop with the IMU's magnetometer off (gyro-only heading).
imu:
  mag_tau: 0
  accel_tau: 0
