"""Tracking pushed objects in video, bootstrap learning, the viewer and the command line."""
