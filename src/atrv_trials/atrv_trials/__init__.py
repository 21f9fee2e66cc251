"""Offline tooling: the door_trials CLI, trial analysis, plots, simulated-stack runs."""
