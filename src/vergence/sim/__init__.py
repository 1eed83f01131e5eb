"""Embedded MuJoCo simulation: scene assembly, physics world, headless stereo rendering,
target trajectories."""
