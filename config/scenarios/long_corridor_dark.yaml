# A long dark stretch on the long corridor: markers every 2.5 m, but the camera sees none for
# the 40 m between x = 60 and x = 100 (80 s at 0.5 m/s), each way. Starts westbound, 10 m
# before the dark.
base: long_corridor
name: long_corridor_dark
description: The long corridor, markers every 2.5 m, no fixes for 40 m in the middle.
start: [110.0, 0.0, 3.141593]
path:
  waypoints: [[165.5, 0], [1.5, 0]]
camera:
  blind: [{x: [60, 100]}]
