"""System-test harness: real node executables, real DDS, bounded waits.

Process management (domain leases, `ProcessGroup`, `wait_until`, `WaitTimeout`) is
`atrv_trials.processes`, shared with `door_trials demo`; this module adds `RosProbe`, the test's
own rclpy node on the run's domain (wait for a node, topic, service or message predicate with a
timeout, call services, publish).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from atrv_common.waiting import WaitTimeout, wait_until  # noqa: F401
from atrv_trials.processes import (  # noqa: F401  (re-exported for tests)
    DomainLease,
    ManagedProcess,
    ProcessGroup,
    allocate_domain,
    executable,
    ros_env,
)
from atrv_trials.spun_node import SpunNode

REPO_ROOT = Path(__file__).resolve().parent.parent
INSTALL = REPO_ROOT / 'ros2_ws' / 'install'
CONFIG = REPO_ROOT / 'config'


class RosProbe(SpunNode):
    """The test's own rclpy node, spun on a background thread, in the run's domain."""

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        super().__init__(domain_id, name)

    # -- graph ---------------------------------------------------------------------------------
    def node_names(self) -> set[str]:
        return {(ns.rstrip('/') + '/' + n) for n, ns in
                self.node.get_node_names_and_namespaces()}

    def wait_for_node(self, fq_name: str, timeout_s: float = 10.0) -> None:
        fq_name = fq_name if fq_name.startswith('/') else '/' + fq_name
        wait_until(lambda: fq_name in self.node_names(), timeout_s, f'node {fq_name} on the graph')

    def wait_for_service(self, name: str, srv_type: Any, timeout_s: float = 10.0):
        """This probe's (kept) client for `name`, once a server is ready."""
        client = self.client(srv_type, name)
        wait_until(client.service_is_ready, timeout_s, f'service {name}')
        return client

    def call(self, name: str, srv_type: Any, request: Any = None, timeout_s: float = 10.0,
             resend_s: float | None = None):
        """Call a service and wait for its response (`SpunNode.call_service`, raising).

        `resend_s`, for requests that are safe to repeat: right after a server starts, Fast
        DDS can drop its first response ('failed to send response (timeout): client will not
        receive response') because it has not yet matched this client's response reader.
        """
        self.wait_for_service(name, srv_type, timeout_s)
        reply = self.call_service(srv_type, name,
                                  request if request is not None else srv_type.Request(),
                                  timeout_s, resend_s)
        if reply is None:
            raise WaitTimeout(f'timed out after {timeout_s:.1f} s waiting for response from '
                              f'{name}')
        return reply

    # -- topics --------------------------------------------------------------------------------
    def subscribe(self, topic: str, msg_type: Any, qos: Any = 10, keep: int = 10000) -> Inbox:
        inbox = Inbox(keep)
        self.node.create_subscription(msg_type, topic, inbox.put, qos)
        return inbox

    def wait_for_message(self, topic: str, msg_type: Any,
                         predicate: Callable[[Any], bool] = lambda m: True,
                         timeout_s: float = 10.0, qos: Any = 10) -> Any:
        return self.subscribe(topic, msg_type, qos).wait_for(predicate, timeout_s, topic)

    def publisher(self, topic: str, msg_type: Any, qos: Any = 10):
        return self.node.create_publisher(msg_type, topic, qos)


def wait_status(diag: Inbox, name: str, predicate: Callable[[Any], bool] = lambda s: True,
                timeout_s: float = 5.0, after: float = -math.inf) -> Any:
    """The first DiagnosticStatus called `name` (satisfying `predicate`) in a /diagnostics
    inbox at or after `after`."""
    def match(msg):
        return any(s.name == name and predicate(s) for s in msg.status)
    msg = diag.wait_for(match, timeout_s, f'diagnostics {name}', after=after)
    return next(s for s in msg.status if s.name == name and predicate(s))


def latched_qos():
    """Transient-local, reliable, depth 1: the contract's latched topics."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      reliability=ReliabilityPolicy.RELIABLE)


class Inbox:
    """Messages received on one subscription, with their arrival times (monotonic s)."""

    def __init__(self, keep: int) -> None:
        self._cond = threading.Condition()
        self._keep = keep
        self.messages: list[tuple[float, Any]] = []

    def put(self, msg: Any) -> None:
        with self._cond:
            self.messages.append((time.monotonic(), msg))
            if len(self.messages) > self._keep:
                del self.messages[: len(self.messages) - self._keep]
            self._cond.notify_all()

    def latest(self) -> Any | None:
        with self._cond:
            return self.messages[-1][1] if self.messages else None

    def since(self, t: float) -> list[Any]:
        return [m for _, m in self.stamped_since(t)]

    def stamped_since(self, t: float) -> list[tuple[float, Any]]:
        """(arrival time, message) pairs that arrived at or after t."""
        with self._cond:
            return [(ts, m) for ts, m in self.messages if ts >= t]

    def wait_for(self, predicate: Callable[[Any], bool], timeout_s: float,
                 what: str = 'message', after: float = -math.inf) -> Any:
        return self.wait_for_stamped(predicate, timeout_s, what, after)[1]

    def wait_for_stamped(self, predicate: Callable[[Any], bool], timeout_s: float,
                         what: str = 'message', after: float = -math.inf) -> tuple[float, Any]:
        """The first (arrival time, message) at or after `after` that satisfies `predicate`."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for ts, msg in self.messages:
                    if ts >= after and predicate(msg):
                        return ts, msg
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise WaitTimeout(f'timed out after {timeout_s:.1f} s waiting for {what} '
                                      f'({len(self.messages)} messages seen)')
                self._cond.wait(min(remaining, 0.05))


def start_emulated_arm(group: ProcessGroup, device_dir: Path, params_file: Path, *,
                       driver_args: Iterable[str] = (),
                       timeout_s: float = 20.0) -> tuple[ManagedProcess, ManagedProcess]:
    """The arm rig the arm tests and benches share: atrv_sim's arm_emulator making its ptys in
    `device_dir`, then clutch_arm_driver's arm_driver on them. Returns (emulator, driver); the
    caller waits for the driver's controller to go active in its own way. `driver_args` are
    more `--ros-args` items for the driver."""
    device_dir = Path(device_dir)
    emulator = group.start('atrv_sim', 'arm_emulator', params_file=params_file,
                           ros_args=['-p', f'device_dir:={device_dir}'])
    wait_until(lambda: (device_dir / 'can0').exists() and (device_dir / 'firmata').exists(),
               timeout_s, 'arm emulator ptys')
    driver = group.start('clutch_arm_driver', 'arm_driver', params_file=params_file,
                         ros_args=['-p', f'can_channel:={device_dir}/can0',
                                   '-p', f'firmata_port:={device_dir}/firmata',
                                   *driver_args])
    return emulator, driver
