# Two robots in the same warehouse: r1 drives the default loop, r2 a loop the other way round
# through the first aisle (north lane) and back along the south perimeter. They meet in the
# first aisle, where each hides markers from the other's camera. One log per robot.
base: warehouse_loop
name: two_robots
description: r1 on the default loop, r2 the other way through the first aisle; they meet there.
robots:                # each: name (keys, log), robot file, start, path (default: the top-level ones)
  - name: r1
  - name: r2
    start: [40.0, 0.6, 3.141593]
    path:
      waypoints: [[40, 0.6], [-1.5, 0.6], [-1.5, -3.5], [41.5, -3.5], [41.5, 0.6]]
      speed: 0.8
