"""Cameras, stereo frames and pose trackers (RM-GA, blob triangulation, oracle)."""
