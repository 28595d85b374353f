# The default scenario: a ~210 m loop through three aisles of the simulated warehouse,
# markers every 2.5 m on the shelf faces, camera looking 45° left of forward.
# Every key the simulator knows is here, with its unit; other scenarios start from this file
# (`base: warehouse_loop`) and change only what makes them different. See docs/simulator.md.
name: warehouse_loop
description: Serpentine loop through three aisles and back along the perimeter, markers every 2.5 m.
map: warehouse         # the marker map the estimator is given (config/maps/NAME.yaml)
robot: default         # the robot file: nominal geometry and camera (config/robots/NAME.yaml)
duration: 300          # s of simulated time
seed: 1
start: [0.0, 0.0, 0.0] # x, y, yaw of the robot at t = 0
initial_known: true    # write the start pose into the log header (a docked robot knows it)
robot_radius: 0.35     # m, footprint of a robot that hides markers from another robot's camera
rates: {odom: 100, imu: 100, camera: 10}   # Hz; imu 0 or camera 0 switches that sensor off
clocks:                # each sensor samples at k/rate + N(0, jitter) s of true time and stamps the
                       # sample on its own clock: stamp = true·(1 + drift_ppm·1e-6) + offset
  odom: {offset: 0.0, jitter: 0.0005, drift_ppm: 0}     # the robot's own clock: the reference
  imu: {offset: 0.002, jitter: 0.0005, drift_ppm: 20}   # chip timestamps, 2 ms late, 20 ppm fast
  camera: {offset: 0.003, jitter: 0.001, drift_ppm: 0}  # exposure time estimate 3 ms late
path:
  mode: follow         # follow (pure pursuit along waypoints) | shuttle (back and forth,
                       # turning in place at each end) | rotate (in place) | still
  waypoints: [[0, 0], [40, 0], [42.5, 0], [42.5, 4], [40, 4], [0, 4], [-2.5, 4], [-2.5, 8], [0, 8],
              [40, 8], [43.5, 8], [43.5, 12], [-3.5, 12], [-3.5, 0]]
  loop: true
  speed: 1.0           # m/s cruising
  max_yaw_rate: 0.8    # rad/s (rotate: the spin rate)
  max_accel: 0.5       # m/s²
  max_yaw_accel: 3.0   # rad/s²
  lookahead: 0.8       # m, pure pursuit
  control_rate: 50     # Hz, the controller's tick; (v, ω) are held in between
  reverse_every: 0     # s, rotate only: change direction this often (0: never)
  dwell: 0             # s, shuttle only: stand this long at each end before turning in place
encoders:              # how the simulated wheels differ from the robot file's nominal geometry
  radius_error: [0.002, -0.001]   # fraction; left and right wheel (dead wheels: x and y wheel)
  wheel_base_error: 0.01          # fraction (diff drive)
  noise: 0.001                    # m of wheel travel per √m travelled, white
  slip_accel: 0.01                # driven wheels spin (brake: skid) by this fraction per m/s²
  slip_turn: 0.005                # wheel differential overstates a turn, fraction per rad/s
  misalignment: [0.0, 0.0]        # rad, dead wheels only: x and y wheel axes off base_link axes
  slip_sigma: [0.0, 0.0]          # random slip per wheel: fraction per rad/s of turn, per m/s²
  slip_tau: 1.0                   # s, correlation time of the random slip
  skid_rate: 0.0                  # per metre of wheel travel: a wheel spins or locks briefly
  skid_size: 0.0                  # m, sigma of the travel a skidding wheel counts wrongly
  skid_duration: 0.3              # s over which a skid is counted
  slide: 0.0                      # m/√rad: the base slides in turns, unseen by the wheels
imu:                   # a chip that fuses gyro, accelerometer and magnetometer into a yaw
  offset: 0.5          # rad, heading of the chip's reference to the map (any constant is fine)
  white: 0.0005        # rad, white noise on each reported yaw
  resolution: 0.0011   # rad, quantisation of the reported yaw (1/16°, as a BNO055 reports)
  gyro_noise: 0.0003   # rad/√s, angle random walk of the integrated gyro
  gyro_bias: 0.0005    # rad/s, gyro bias at power-up
  bias_walk: 0.00002   # rad/s/√s, random walk of the bias
  scale_error: 0.002   # fraction, gyro scale factor error
  mag_tau: 20          # s, time constant pulling the yaw toward the magnetometer (0: no mag)
  mag_noise: 0.01      # rad, white noise of the magnetometer heading
  mag_disturbance: 0.3 # rad, peak deflection of the magnetometer at a steel rack's face (17°)
  mag_range: 0.8       # m, the deflection decays as exp(-distance/mag_range) from each rack
  mag_period: 2.7      # m, and alternates along the rack with the upright spacing
  dip_deg: 65          # magnetic inclination; a tilt error ε gives a heading error ε·tan(dip)
  accel_tau: 0.5       # s, acceleration leaks into the tilt estimate through this low-pass (0: off)
camera:
  max_range: 5.0       # m
  max_view_deg: 60     # beyond this angle between the marker's normal and the line of sight, no fix
  min_px: 20           # marker narrower than this in the image: no fix
  latency: 0.05        # s from exposure to the fix being published
  range_sigma: [0.002, 0.003]     # (a + b·r²)/cos(view), m
  bearing_sigma: 0.001            # rad
  orient_sigma: [0.004, 0.006]    # a + b·r, rad
  outlier_rate: 0.0    # probability a fix jumps 0.5–2 m (a misread or a reflection)
  ambiguity_deg: 25    # views within this of frontal also carry the mirrored hypothesis as `alt`
  flip_rate: 0.0       # probability such a fix reports the wrong hypothesis, the right one as alt
  blind: []            # [{t: [from, to]}, {x: [x0, x1], y: [y0, y1]}]: no fixes there (dark)
  misid_rate: 0.0      # probability a fix names another marker of the map (a misread id)
  latency_jitter: 0.0  # s, mean exponential extra delay of a fix (model camera)
  mount_yaw: 0.0       # rad, camera turned about base_link z from the robot file's mounting (model camera)
render:                # the rendered camera (--camera render); every key optional, defaults shown
  shelf_height: 2.5    # m, racks are taller than anything the camera looks at
  wall_margin: 6.0     # m, perimeter walls this far outside the shelves and markers
  wall_height: 6.0     # m
  post_spacing: 2.7    # m between rack uprights along every long shelf face (0: none)
  post_width: 0.08     # m
  post_standoff: 0.03  # m, uprights stand this far in front of the face
  marker_black: 25     # grey of the printed black at unit lighting
  marker_white: 215    # grey of the printed white
  supersample: 3       # of marker patches (one less for markers 40 px and larger)
  background_scale: 2  # floor, walls and shelf faces drawn at 1/scale resolution
  exposure: 0.005      # s, motion blur integrates the camera's motion over this
  motion_blur: true
  defocus_sigma: 0.5   # px, gaussian part of the blur
  lighting_amplitude: 0.35  # relative swing of the light along the aisles
  light_spacing: 6.0   # m between ceiling lights along x
  vignetting: 0.25     # relative fall-off at the image corners
  dark_gain: 0.0       # lighting inside the camera's blind regions (0: lights off)
  read_noise: 1.5      # grey levels
  shot_noise: 0.03     # variance per grey level of signal
  jpeg_quality: 85     # 0: no compression
  drop_rate: 0.01      # probability a frame is lost between sensor and front end
  latency_jitter: 0.004  # s, mean of the exponential extra delay on top of camera.latency
  passing_rate: 0.03333333333333333  # per second: someone crosses the view every 30 s
  world_seed: 0        # seeds the clutter: the warehouse looks the same in every run
