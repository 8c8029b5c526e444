# A rectangular box, lying on its largest face. Frame: origin at the centre, axes along the edges.
name: box
shape: box
size: [0.10, 0.07, 0.05]   # x, y, z in metres
mass: 0.25                 # kg
color: [0.86, 0.16, 0.12]  # RGB in [0, 1]; distinct from the table and the arm for segmentation
