"""This folder's helpers (door_opener_fakes, kinematics_reference) import by name, under colcon
test or pytest alike; the suite's hypothesis profiles apply when these tests run on their own."""

import sys
from pathlib import Path

from atrv_testing.hypothesis_profiles import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
load_profile()
