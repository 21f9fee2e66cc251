"""The one bounded wait of the project (ROS-free).

`wait_until()` polls a condition; running out raises `WaitTimeout`, an AssertionError, so in a
test it is a failure (never an error, never a hang).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


class WaitTimeout(AssertionError):
    """A bounded wait ran out: the thing under test did not happen in time."""


def wait_until(predicate: Callable[[], Any], timeout_s: float, what: str,
               poll_s: float = 0.01) -> Any:
    """Poll `predicate` until it returns a truthy value; raise WaitTimeout after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise WaitTimeout(f'timed out after {timeout_s:.1f} s waiting for {what}')
        time.sleep(poll_s)
