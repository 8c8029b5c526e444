# The mis-tuned simulator: the same scene as an engineer with a tape measure and a guess would set it up.
# Its recordings play the part of synthetic training data; the engine baseline predicts with it.
# Centre of mass at the geometric centre, friction guessed, masses weighed 25 % heavy, some bounce.
name: virtual
physics_hz: 240
gravity: 9.81
ground_friction: 0.3
finger_friction: 0.5
restitution: 0.2
rolling_friction: 0.0
spinning_friction: 0.0
mass_scale: 1.25
com_offsets: {}
com_seed: null              # null: objects not listed have their centre of mass at the geometric centre
com_offset_radius: 0.0
