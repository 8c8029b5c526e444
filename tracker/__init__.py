"""Tracking pushed objects in video: the particle filter, its motion and observation models, and bootstrap
learning."""
