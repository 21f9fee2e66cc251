"""The system tests' set-up: this folder's helpers (rosharness, stack, door_opener_standins)
import by name, the fixtures of rosharness_fixtures, and the suite's hypothesis profiles.

Kept here, not at the repository root, so that no package's own tests (src/*/test) can lean on
this folder.
"""

import sys
from pathlib import Path

from atrv_testing.hypothesis_profiles import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
load_profile()

from rosharness_fixtures import (  # noqa: E402, F401  (fixtures and hook, found by name)
    probe,
    procs,
    pytest_runtest_makereport,
    ros_domain,
)
