"""Independent MCAP readers for the tests: a recorded trial read back by mcap-ros2 and rosbags."""
