# The reference world: its recordings play the part of real observations (docs/design.md, the two worlds).
#
# Friction and restitution in Bullet are products of the two bodies' coefficients, so the objects carry
# 1.0 and the table and the finger carry the pair values below.
name: real
physics_hz: 240
gravity: 9.81
ground_friction: 0.45
finger_friction: 0.3
restitution: 0.0
rolling_friction: 0.0002   # metres; "a little", on the object
spinning_friction: 0.0005  # metres; "a little", on the object
mass_scale: 1.0
# Each object's centre of mass, offset from its geometric centre (volume centroid) in the object's frame,
# metres. Drawn once, uniformly in a ball of radius 0.015 m, by
#   rng = numpy.random.default_rng(20261213); per object in this order: d = rng.normal(size=3);
#   d /= |d|; r = 0.015 * rng.uniform() ** (1/3); offset = round(d * r, 4)
# and kept here. Objects not listed (meshes given by path) get an offset drawn the same way from
# default_rng([com_seed, crc32(name)]).
com_offsets:
  box: [0.0043, 0.0006, -0.0136]
  cylinder: [0.0021, -0.0047, 0.0086]
  polyflap: [0.0131, -0.0065, 0.0027]
  tallbox: [0.0034, 0.008, -0.003]
com_seed: 20261213
com_offset_radius: 0.015
