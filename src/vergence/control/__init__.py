"""Controllers: hand PBVS outer loop, eye-vergence inner loop, joint servos, safety layer."""
