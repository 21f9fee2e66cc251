"""pytest fixtures over rosharness: a domain, a process group and a probe per test."""

from __future__ import annotations

import pytest

from rosharness import INSTALL, REPO_ROOT, ProcessGroup, RosProbe, allocate_domain


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)


@pytest.fixture
def ros_domain():
    lease = allocate_domain()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def procs(request, ros_domain, tmp_path):
    """Processes started by the test; all ended by PID at teardown, logs shown on failure."""
    group = ProcessGroup(ros_domain, tmp_path, install=INSTALL, cwd=REPO_ROOT)
    try:
        yield group
    finally:
        group.stop_all()
        failed = any(getattr(request.node, f'rep_{w}', None) is not None
                     and getattr(request.node, f'rep_{w}').failed for w in ('setup', 'call'))
        if failed:
            print(group.logs())


@pytest.fixture
def probe(ros_domain):
    p = RosProbe(ros_domain)
    try:
        yield p
    finally:
        p.close()
