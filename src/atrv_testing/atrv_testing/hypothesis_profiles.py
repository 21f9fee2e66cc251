"""The suite's hypothesis profiles, loaded by each test folder's conftest.py, so a package's tests
run alone (pytest in the package, colcon test) with the settings of the whole suite.

No deadlines: two cores shared with running nodes make per-example timing meaningless.
HYPOTHESIS_PROFILE picks the profile: 'dev' (default) or 'ci' (scripts/run_tests).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

PROFILES = {
    'ci': {'deadline': None, 'max_examples': 300,
           'suppress_health_check': [HealthCheck.too_slow]},
    'dev': {'deadline': None, 'max_examples': 50},
}


def load_profile() -> str:
    """Register the profiles and load the one HYPOTHESIS_PROFILE names; returns its name."""
    for name, values in PROFILES.items():
        settings.register_profile(name, **values)
    name = os.environ.get('HYPOTHESIS_PROFILE', 'dev')
    settings.load_profile(name)
    return name
