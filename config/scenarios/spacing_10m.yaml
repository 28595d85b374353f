# Marker spacing sweep: the default loop with markers every 10 m on the shelf faces.
base: warehouse_loop
name: spacing_10m
description: The default loop with markers every 10 m.
map: warehouse_10m
