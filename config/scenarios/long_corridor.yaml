# The reference robot's corridor, built again: 167 m with markers on both walls every 2.5 m,
# driven up and down at 0.5 m/s with a turn in place at each end, on wheels that err the way
# real ones do (slip in turns and under acceleration, skids, the platform sliding in turns,
# misread marker ids, late fixes). Keys not given are warehouse_loop's. Replay with --no-imu
# for the encoder-only robot of the reference log.
base: warehouse_loop
name: long_corridor
description: 167 m corridor up and down, markers every 2.5 m on both walls, realistic wheels.
map: long_corridor_2_5m
duration: 600
start: [137.0, 0.0, 0.0]
path:
  mode: shuttle
  waypoints: [[1.5, 0], [165.5, 0]]
  speed: 0.5
  dwell: 10
encoders:                         # calibrated so that the estimators of before issue 18 err as
                                  # much here as on the reference robot's log (docs/simulator.md)
  radius_error: [0.003, 0.0]      # left wheel 0.3 % large: the heading drifts 7.5 mrad a metre
  wheel_base_error: 0.015
  noise: 0.002                    # m/√m
  slip_accel: 0.02                # per m/s²
  slip_turn: 0.005                # per rad/s
  slip_sigma: [0.15, 0.02]        # random slip: per rad/s of turn, per m/s² of acceleration
  slip_tau: 1.0                   # s
  skid_rate: 0.01                 # per metre of wheel travel
  skid_size: 0.015                # m
  skid_duration: 0.3              # s
  slide: 0.01                     # m/√rad: the base slides in turns
camera:
  misid_rate: 0.01                # 1 % of the fixes name another marker of the map
  latency_jitter: 0.05            # s, mean extra delay: some fixes arrive 0.2-0.3 s late
