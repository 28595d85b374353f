# A marker moved while the robot works: marker 30 (row 1, south face, seen in the first aisle)
# is bumped 0.3 m east along the shelf 60 s into the run, after the robot's first pass. The
# estimator has the old map; from the next lap on, every fix from marker 30 is 0.3 m off.
# The service should flag it as suspect within a few passes and keep the pose steady.
base: warehouse_loop
name: marker_moved_midrun
description: The default loop; marker 30 moves 0.3 m along the shelf at t = 60 s.
duration: 700
moved_markers:         # id: where the marker really is (map frame, m and rad), from `at` s on
  30: {x: 6.55, y: 1.25, yaw: -1.570796, at: 60}
