# A dark aisle: the lights are off in the first aisle between x = 8 and 38 m, so the camera
# sees no marker for the ~30 s it takes to drive through; odometry and IMU carry the estimate.
base: warehouse_loop
name: dark_aisle
description: The default loop with the camera blind for 30 m (about 30 s) of the first aisle.
camera:
  blind:               # no fixes while the robot is inside the region (and time window, if given)
    - {x: [8.0, 38.0], y: [-1.0, 1.0]}
