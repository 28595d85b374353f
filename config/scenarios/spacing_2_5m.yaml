# Marker spacing sweep: the default loop with markers every 2.5 m (the default map), so that the
# sweep spacing_1m … spacing_10m is complete under one name pattern.
base: warehouse_loop
name: spacing_2_5m
description: The default loop with markers every 2.5 m.
map: warehouse
