"""Controllers, RL training and evaluation for tire-env."""
