"""This folder's helpers (door_opener_fakes, kinematics_reference) import by name, under colcon
test or pytest alike."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
