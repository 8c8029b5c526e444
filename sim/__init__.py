"""The pybullet world: the Katana arm and finger, the table, objects, camera, world profiles, push trials."""
