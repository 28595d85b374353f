# Marker spacing sweep on the long corridor: markers every 20 m on each wall.
base: long_corridor
name: long_corridor_20m
description: The long corridor with markers every 20 m on both walls, realistic wheels.
map: long_corridor_20m
