# The engine baseline's "imported" world: a real planar push (pushtrack import mitpush / omnipush / zhou)
# replayed in pybullet (sim/imported.py, docs/import.md). Give another file with --engine-config: the keys it
# sets replace these, and replace the trial's own friction (meta.json friction.ground / friction.probe).
physics_hz: 240            # physics steps a second; dt of the trial / round(dt * physics_hz) exactly
solver_iterations: 100     # Bullet's default is 50 ...
solver_residual_threshold: 1.0e-12  # ... stopped early at 1e-7: not converged, the result moved with the step
                           # size (0.16 mm a push on tri1 between 240 and 1000 Hz; 0.06 mm with these two)
gravity: 9.81
ground_friction: 0.3       # object-surface, when the trial's meta.json has no friction.ground: a guess (quasi-
                           # static pushing does not depend on it; docs/import.md measures how little)
probe_friction: 0.25       # probe-object, when the trial has no friction.probe (the MIT logs' nominal 0.25)
collision_margin: 0.0001   # m, on every body: Bullet's default rounds corners and puts contact 0.4 mm off
ground_thickness: 0.1      # m: a thick box, not a plane (a plane gave a box two diagonal contacts)
ground_size: 1.0           # m, the ground box's side, centred under the object's start
probe_mass: 1.0            # kg: held by a fixed constraint whose pivot follows finger.txt each physics step
probe_max_force: 1000.0    # N the constraint may use (a push of these logs needs a few N)
constraint_erp: 1.0        # the share of the probe's offset from its path the constraint removes each step
                           # (Bullet's erp; its default 0.2 left the probe 4 steps behind: 0.17 mm at 240 Hz)
restitution: 0.0
smooth_support_corners: 4  # a convex outline of more than 6 corners (the ellipses' 128) stands on this many,
                           # evenly spread, under a separate wall piece of its whole outline (128: on all; on
                           # that ring the result moved 2 mm a push with the step size)
