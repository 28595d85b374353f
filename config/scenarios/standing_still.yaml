# Standing still for 60 s in the first aisle: encoders must report nothing, the IMU only its
# drift and noise, the camera the same markers over and over.
base: warehouse_loop
name: standing_still
description: Parked for 60 s in the first aisle.
duration: 60
start: [10.0, 0.0, 0.0]
path:
  mode: still
