"""Test-suite wide set-up: hypothesis profiles and the fixtures of tests/rosharness.py."""

import os

from hypothesis import HealthCheck, settings

pytest_plugins = ['rosharness_fixtures']

# No deadlines: two cores shared with running nodes make per-example timing meaningless.
settings.register_profile('ci', deadline=None, max_examples=300,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile('dev', deadline=None, max_examples=50)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'dev'))
