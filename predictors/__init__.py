"""Prediction of pushed-object motion: SE(3) helpers, the trial format, experts and metrics.

Never imports pybullet: a prediction needs no simulator.
"""
