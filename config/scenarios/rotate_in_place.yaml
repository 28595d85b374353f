# Pure rotation in place in the first aisle: the gyro's scale error and the wheels' turn slip are
# all there is to see; the position must stay put.
base: warehouse_loop
name: rotate_in_place
description: Spinning in place at 0.5 rad/s in the first aisle, changing direction every 25 s.
duration: 100
start: [10.0, 0.0, 0.0]
path:
  mode: rotate
  max_yaw_rate: 0.5    # rad/s, the spin rate
  reverse_every: 25    # s
