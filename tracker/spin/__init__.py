"""The spin of a rotationally symmetric object about its axis, which no silhouette shows: its symmetry axis
(symmetry), the quasi-static mechanics of pushing (quasi_static), and one simulated step (simulated)."""
