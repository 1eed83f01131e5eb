"""Robot and camera interfaces (protocols) and their simulated implementations."""
