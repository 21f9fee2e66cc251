"""The system-test harness itself: real executables, our own domain, loopback only, bounded."""

import os
import subprocess
import sys
import textwrap
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import ListParameters

from rosharness import REPO_ROOT, WaitTimeout, allocate_domain

pytestmark = pytest.mark.system


def test_node_joins_graph_and_is_ended_by_pid(procs, probe, ros_domain):
    proc = procs.start('atrv_sim', 'sim_world', node_name='harness_check')
    probe.wait_for_node('/harness_check', timeout_s=15)
    reply = probe.call('/harness_check/list_parameters', ListParameters, timeout_s=10)
    assert 'use_sim_time' in reply.result.names
    msg = probe.wait_for_message('/diagnostics', DiagnosticArray, timeout_s=10)
    assert msg.status

    env = open(f'/proc/{proc.pid}/environ', 'rb').read().split(b'\0')
    assert b'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in env
    assert f'ROS_DOMAIN_ID={ros_domain}'.encode() in env

    proc.stop()
    assert not proc.alive()


def test_domains_are_exclusive():
    a, b = allocate_domain(), allocate_domain()
    try:
        assert a.domain_id != b.domain_id
    finally:
        a.release()
        b.release()


def test_missing_node_times_out_as_failure(probe):
    start = time.monotonic()
    with pytest.raises(WaitTimeout):
        probe.wait_for_node('/nobody_here', timeout_s=1.0)
    assert time.monotonic() - start < 5.0
    assert issubclass(WaitTimeout, AssertionError)


def test_node_that_never_comes_up_fails_the_test(tmp_path):
    """Run a throw-away test through pytest: a node that never appears is a FAILED test."""
    inner = tmp_path / 'test_inner.py'
    inner.write_text(textwrap.dedent('''
        def test_never_up(procs, probe):
            procs.start_command(['sleep', '60'], label='not_a_node')
            probe.wait_for_node('/never_up', timeout_s=2.0)
    '''))
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'rosharness_fixtures', str(inner),
         '-o', f'pythonpath={REPO_ROOT / "tests"}', '-o', 'addopts=', '--rootdir', str(tmp_path)],
        capture_output=True, text=True, timeout=60, cwd=tmp_path, env=dict(os.environ))
    elapsed = time.monotonic() - start
    assert result.returncode == 1, result.stdout + result.stderr
    summary = result.stdout.strip().splitlines()[-1]
    assert '1 failed' in summary and 'error' not in summary, result.stdout
    assert '===== not_a_node' in result.stdout, 'the failing test shows the process logs'
    assert elapsed < 45
