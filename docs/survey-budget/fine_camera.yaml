# Error budget of `vitagloc bench survey` (docs/survey.md): the default loop with a camera ten
# times more precise (range, bearing and orientation sigmas); each observation's covariance
# says so, as a real front end's would.
base: warehouse_loop
name: survey_budget_fine_camera
description: The default loop with a camera ten times more precise.
camera:
  range_sigma: [0.0002, 0.0003]
  bearing_sigma: 0.0001
  orient_sigma: [0.0004, 0.0006]
