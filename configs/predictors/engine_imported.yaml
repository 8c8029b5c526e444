# The engine baseline's "imported" world: a real planar push (pushtrack import mitpush / omnipush / zhou)
# replayed in pybullet (sim/imported.py, docs/import.md). Give another file with --engine-config: the keys it
# sets replace these, and replace the trial's own friction (meta.json friction.ground / friction.probe).
physics_hz: 240            # physics steps a second; dt of the trial / round(dt * physics_hz) exactly
solver_iterations: 100     # Bullet's default is 50 ...
solver_residual_threshold: 1.0e-12  # ... and it stops at a residual of 1e-7: with those two the final positions
                           # moved 0.04 mm a push (at most 1.1 mm) on 280 real pushes (docs/import.md)
gravity: 9.81
ground_friction: 0.3       # object-surface, when the trial's meta.json has no friction.ground: a guess (0.15 or
                           # 0.45 moved the final positions 0.12 mm a push, the mean error 0.02 mm)
probe_friction: 0.25       # probe-object, when the trial has no friction.probe (the MIT logs' nominal 0.25)
collision_margin: 0.0001   # m, of the ground and the probe; the object's convex pieces keep pybullet's fixed 1 mm,
                           # which a 1 mm thinner probe makes up for (sim/imported.py)
ground_thickness: 0.1      # m: the ground is a thick box, not a plane
ground_size: 1.0           # m, the ground box's side, centred under the object's start
probe_mass: 1.0            # kg, held by a fixed constraint whose pivot follows finger.txt each physics step
                           # (0.1 or 10 kg moved the final positions 0.03 / 0.015 mm a push)
probe_max_force: 1000.0    # N the constraint may use (a push of these logs needs a few N)
constraint_erp: 1.0        # the share of the probe's offset from its path the constraint removes each step
                           # (Bullet's erp; its default 0.2 left the probe 4 steps behind: 0.17 mm at 240 Hz
                           # and 10 mm/s; the final positions moved 0.05 mm a push)
restitution: 0.0
smooth_support_corners: 4  # a convex outline of more than 6 corners (the ellipses' 128) stands on this many,
                           # evenly spread (128: on all, 27x slower)
ground_contact_stiffness: 100000.0 # N/m at each contact of the ground (0: rigid). Compliant, so that the share of
ground_contact_damping: 300.0    # the weight each corner carries is determinate: rigid, Bullet's solver shared it
                           # out differently at each step size (a file's mean error moved 0.1-0.3 mm between 240
                           # and 1000 Hz). 300 N s/m is about critical for a quarter of a 1 kg object on 1e5 N/m;
                           # it sinks 0.02 mm. Stiffer is not resolved at 240 Hz (1e6 N/m at 240 Hz put a file's
                           # mean error 0.4 mm from where 1e6 at 1000 Hz and 1e5 at either rate put it; docs/import.md)
