# The push scene shared by both worlds: table, arm, camera, and how random push trials are drawn.
table:
  size: [0.80, 0.80, 0.04]     # x, y, thickness; its top is the world's z = 0
  center_xy: [0.22, 0.0]
  color: [0.78, 0.78, 0.76]
arm:
  base_xyz: [0.0, 0.0, 0.0]    # the Katana's mounting plane stands on the table
  joint_force: 60.0            # N m: enough to hold the stretched arm (about 7 N m at J2) and push
  position_gain: 0.3
finger:
  tip_radius: 0.015
  rod_radius: 0.0025
  rod_length: 0.10
camera:
  width: 320
  height: 240
  fov_y_deg: 50.0
  target: [0.22, 0.0, 0.0]     # the workspace's centre on the table
  distance: 0.65               # metres from the target
  elevation_deg: 45.0          # looking down at 45 degrees
  azimuth_deg: -50.0           # seen from in front of the arm and to one side (0: on the +x axis)
  near: 0.05
  far: 3.0
trial:
  rate_hz: 15                  # 15 samples a second ...
  steps: 150                   # ... for 10 s: 151 poses
  settle_s: 0.3                # the object settles on the table before step 0
  solver_iterations: 20        # Bullet's default is 50; 20 moved final box positions by < 1 cm and runs 1.7x faster
push:
  object_radius: [0.19, 0.27]  # distance of the object from the arm's base axis
  object_bearing_deg: [-40, 40]
  min_radius: 0.16             # the tip's path and the object ahead of it stay this far from the base axis
  length: 0.25                 # straight push of about 0.25 m ...
  length_spread: 0.2           # ... +-20 %
  approach_gap: [0.02, 0.04]   # the push starts 2-4 cm before contact
  lateral_fraction: 0.8        # aim at most this fraction of the object's half-width off its centre
  height_margin: 0.004         # tip centre at least this far above the table and below the top
  pitches_deg: [-90, -80, -70, -60, -50]  # steepest finger first; the first that reaches the whole path
  max_draws: 200
