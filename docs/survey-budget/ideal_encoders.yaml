# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with wheels that
# count the true travel (no radius, wheel-base or slip error, no noise); the robot file, and so
# the survey's noise model, is unchanged.
base: warehouse_loop
name: survey_budget_ideal_encoders
description: The default loop with perfect wheel encoders (the noise model unchanged).
encoders:
  radius_error: [0.0, 0.0]
  wheel_base_error: 0.0
  noise: 0.0
  slip_accel: 0.0
  slip_turn: 0.0
