"""The robot description: the URDF of the ATRV base and its arm, generated from the config."""
