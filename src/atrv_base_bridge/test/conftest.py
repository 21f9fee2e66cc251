"""The suite's hypothesis profiles, also when this package's tests run on their own."""

from atrv_testing.hypothesis_profiles import load_profile

load_profile()
