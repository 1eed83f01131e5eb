"""Task sequencers that run on a system's controller (the humanoid's stacking and screw)."""
