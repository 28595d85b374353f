# Marker spacing sweep on the long corridor: markers every 5 m on each wall.
base: long_corridor
name: long_corridor_5m
description: The long corridor with markers every 5 m on both walls, realistic wheels.
map: long_corridor_5m
