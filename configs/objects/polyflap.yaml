# Two 0.10 x 0.10 x 0.004 m plates joined at 90 degrees along one edge, resting as an "L": one plate on
# the table, one standing up. Frame: origin at the volume centroid; the joined edge runs along y.
name: polyflap
shape: polyflap
plate: [0.10, 0.10, 0.004]  # length, width, thickness of each plate
mass: 0.10
color: [0.15, 0.30, 0.88]
