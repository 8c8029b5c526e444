# A tall box standing on its small face; pushes above its centre of mass topple it.
name: tallbox
shape: box
size: [0.05, 0.05, 0.15]
mass: 0.25
color: [0.85, 0.12, 0.75]
