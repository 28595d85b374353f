# Marker spacing sweep: the default loop with markers every 5 m on the shelf faces.
base: warehouse_loop
name: spacing_5m
description: The default loop with markers every 5 m.
map: warehouse_5m
