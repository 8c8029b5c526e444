# An upright cylinder; a high push can topple it. Frame: origin at the centre, z along the axis.
name: cylinder
shape: cylinder
radius: 0.035
height: 0.10
mass: 0.30
color: [0.12, 0.62, 0.20]
