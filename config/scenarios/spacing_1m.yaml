# Marker spacing sweep: the default loop with markers every 1 m on the shelf faces.
base: warehouse_loop
name: spacing_1m
description: The default loop with markers every 1 m.
map: warehouse_1m
