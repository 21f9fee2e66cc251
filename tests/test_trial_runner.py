"""door_trials' TrialRunner against stand-in /door_opening/start and /lifecycle_manager/startup
servers, over real DDS.

The stand-in is a second rclpy context (its own DDS participant) in this process. A reply that
DDS drops cannot be provoked on purpose, so the stand-in withholds it instead: its callback
publishes the phase a real door_opener would (or, for startup, serves the next request) and
answers only after the runner gave up.
"""

from __future__ import annotations

import threading

import pytest
from rclpy.callback_groups import ReentrantCallbackGroup
from std_msgs.msg import String
from std_srvs.srv import Trigger

from atrv_bringup.description import load_bringup
from atrv_trials.spun_node import SpunNode
from atrv_trials.trial_runner import TrialRunner
from rosharness import RosProbe, latched_qos, wait_until

pytestmark = pytest.mark.system


class StartServer:
    """/door_opening/start that moves the latched phase to `phase` and answers after
    `reply_after_s` (or at once)."""

    def __init__(self, domain_id: int, phase: str | None, reply_after_s: float = 0.0) -> None:
        self.ros = RosProbe(domain_id, name='door_opener')
        self.released = threading.Event()
        self.calls = 0
        self._phase, self._delay_s = phase, reply_after_s
        self._pub = self.ros.node.create_publisher(String, '/door_opening/phase', latched_qos())
        self._pub.publish(String(data='idle'))
        self.ros.node.create_service(Trigger, '/door_opening/start', self._on_start)

    def _on_start(self, request, response):
        self.calls += 1
        if self._phase is not None:
            self._pub.publish(String(data=self._phase))
        self.released.wait(self._delay_s)
        response.success, response.message = True, 'trial started: stand-in'
        return response

    def close(self) -> None:
        self.released.set()
        self.ros.close()


@pytest.fixture
def runner(ros_domain):
    r = TrialRunner(ros_domain)
    try:
        yield r
    finally:
        r.close()


def _serve(ros_domain, runner, **kwargs) -> StartServer:
    server = StartServer(ros_domain, **kwargs)
    wait_until(lambda: runner.phase == 'idle', 10.0, 'the stand-in phase at the runner')
    return server


def test_a_reply_is_returned(ros_domain, runner):
    server = _serve(ros_domain, runner, phase='approach')
    try:
        assert runner.start_trial(timeout_s=10.0) == (True, 'trial started: stand-in')
        assert server.calls == 1
    finally:
        server.close()


def test_a_lost_reply_counts_as_started_once_the_phase_left_idle(ros_domain, runner):
    server = _serve(ros_domain, runner, phase='approach', reply_after_s=30.0)
    try:
        ok, message = runner.start_trial(timeout_s=2.0)
        assert ok and 'reply lost' in message and 'approach' in message, message
        assert server.calls == 1          # not sent again: a second start would be refused
    finally:
        server.close()


def test_no_reply_and_no_phase_change_is_a_failure(ros_domain, runner):
    server = _serve(ros_domain, runner, phase=None, reply_after_s=30.0)
    try:
        assert runner.start_trial(timeout_s=2.0) == (False, '/door_opening/start did not answer')
        assert server.calls == 1
    finally:
        server.close()


def test_startup_is_sent_again_when_its_reply_does_not_come(ros_domain, runner):
    ros = SpunNode(ros_domain, 'lifecycle_manager', threads=2)
    released, calls = threading.Event(), []

    def on_startup(request, response):
        calls.append(1)
        if len(calls) == 1:
            released.wait(10.0)     # the first reply comes too late: as if it were lost
        response.success, response.message = True, 'active: arm_driver, base_bridge'
        return response
    ros.node.create_service(Trigger, '/lifecycle_manager/startup', on_startup,
                            callback_group=ReentrantCallbackGroup())
    try:
        manager = load_bringup('sim').manager
        wait_until(lambda: runner.is_up(manager), 10.0, 'the stand-in manager on the graph')
        assert runner.startup(manager, timeout_s=10.0, resend_s=1.0) == (
            True, 'active: arm_driver, base_bridge')
        assert len(calls) == 2
    finally:
        released.set()
        ros.close()


def test_a_failed_startup_returns_the_managers_message(ros_domain, runner):
    ros = SpunNode(ros_domain, 'lifecycle_manager')

    def on_startup(request, response):
        response.success, response.message = False, 'arm_driver: configure failed: refused'
        return response
    ros.node.create_service(Trigger, '/lifecycle_manager/startup', on_startup)
    try:
        manager = load_bringup('sim').manager
        assert runner.startup(manager, timeout_s=10.0) == (
            False, 'arm_driver: configure failed: refused')
    finally:
        ros.close()
