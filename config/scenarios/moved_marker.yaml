# A marker moved after the map was made: marker 30 (row 1, south face, seen in the first aisle)
# hangs 0.5 m east of where the map says. The estimator gets the old map; the camera sees the
# marker where it is, so every fix from it is 0.5 m off.
base: warehouse_loop
name: moved_marker
description: The default loop with marker 30 moved 0.5 m along the shelf after mapping.
moved_markers:         # id: where the marker really is (map frame, m and rad); world only
  30: {x: 6.75, y: 1.25, yaw: -1.570796}
