"""Process harness for system tests: real node executables, real DDS, bounded waits.

- `allocate_domain()` hands each run a ROS_DOMAIN_ID nobody else on this machine holds (an
  flock'ed file per id), so parallel runs never cross-talk.
- `ProcessGroup` starts executables from `ros2_ws/install/<pkg>/lib/<pkg>/` with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and that domain, captures each one's output to a log
  file, and ends every process by its PID (SIGINT, then SIGTERM, then SIGKILL).
- `RosProbe` is the test's own rclpy node on the same domain: wait for a node, topic, service
  or message predicate with a timeout, call services, publish.

A wait that runs out raises `WaitTimeout`, an AssertionError, so pytest reports a failure (with
the processes' logs), not an error and never a hang.
"""

from __future__ import annotations

import fcntl
import math
import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
INSTALL = REPO_ROOT / 'ros2_ws' / 'install'
CONFIG = REPO_ROOT / 'config'
_LOCK_DIR = Path(tempfile.gettempdir()) / 'atrv-ros-domains'
# Fast DDS computes ports from the domain id; ids above 101 collide with ephemeral ports.
_DOMAIN_RANGE = range(20, 100)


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


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this machine, held until `release()`."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd = fd

    def release(self) -> None:
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1


def allocate_domain() -> DomainLease:
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % len(_DOMAIN_RANGE)
    for i in range(len(_DOMAIN_RANGE)):
        domain = _DOMAIN_RANGE[(start + i) % len(_DOMAIN_RANGE)]
        fd = os.open(_LOCK_DIR / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainLease(domain, fd)
    raise RuntimeError('no free ROS_DOMAIN_ID on this machine')


def ros_env(domain_id: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment every process we start gets: loopback-only discovery, our domain."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    if extra:
        env.update(extra)
    return env


def executable(package: str, name: str) -> Path:
    path = INSTALL / package / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist: run `make setup` (colcon build) first')
    return path


@dataclass
class ManagedProcess:
    name: str
    popen: subprocess.Popen
    log_path: Path
    _log_file: Any = field(repr=False, default=None)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def stop(self, grace_s: float = 5.0) -> int | None:
        """End the process by PID: SIGINT, SIGTERM, SIGKILL, each with a bounded wait."""
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0),
                            (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        return self.popen.poll()


class ProcessGroup:
    """The processes one test started; `stop_all()` ends each by PID, newest first."""

    def __init__(self, domain_id: int, log_dir: Path) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.procs: list[ManagedProcess] = []

    def start(self, package: str, name: str, *, params_file: Path | str | None = None,
              ros_args: Iterable[str] = (), args: Iterable[str] = (), node_name: str | None = None,
              env: dict[str, str] | None = None) -> ManagedProcess:
        """Start `ros2 run package name [args] --ros-args [--params-file F] [ros_args]`."""
        cmd = [str(executable(package, name)), *args]
        extra_ros = list(ros_args)
        if params_file is not None:
            extra_ros = ['--params-file', str(params_file), *extra_ros]
        if node_name is not None:
            extra_ros = ['-r', f'__node:={node_name}', *extra_ros]
        if extra_ros:
            cmd += ['--ros-args', *extra_ros]
        return self.start_command(cmd, label=node_name or name, env=env)

    def start_command(self, cmd: list[str], *, label: str,
                      env: dict[str, str] | None = None) -> ManagedProcess:
        log_path = self.log_dir / f'{len(self.procs):02d}-{label}.log'
        log_file = open(log_path, 'wb')
        log_file.write(('$ ' + ' '.join(cmd) + '\n').encode())
        log_file.flush()
        popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=ros_env(self.domain_id, env),
                                 cwd=REPO_ROOT)
        proc = ManagedProcess(label, popen, log_path, log_file)
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in reversed(self.procs):
            proc.stop()

    def logs(self) -> str:
        parts = []
        for proc in self.procs:
            state = 'running' if proc.alive() else f'exit {proc.popen.returncode}'
            parts.append(f'===== {proc.name} (pid {proc.pid}, {state}) =====\n{proc.log()}')
        return '\n'.join(parts)


class RosProbe:
    """The test's own rclpy node, spun on a background thread, in the run's domain."""

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown races end the loop
                if not self._running:
                    return
                raise

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    # -- graph ---------------------------------------------------------------------------------
    def node_names(self) -> set[str]:
        return {(ns.rstrip('/') + '/' + n) for n, ns in
                self.node.get_node_names_and_namespaces()}

    def wait_for_node(self, fq_name: str, timeout_s: float = 10.0) -> None:
        fq_name = fq_name if fq_name.startswith('/') else '/' + fq_name
        wait_until(lambda: fq_name in self.node_names(), timeout_s, f'node {fq_name} on the graph')

    def wait_for_service(self, name: str, srv_type: Any, timeout_s: float = 10.0):
        client = self.node.create_client(srv_type, name)
        wait_until(client.service_is_ready, timeout_s, f'service {name}')
        return client

    def call(self, name: str, srv_type: Any, request: Any = None, timeout_s: float = 10.0):
        client = self.wait_for_service(name, srv_type, timeout_s)
        future = client.call_async(request if request is not None else srv_type.Request())
        wait_until(future.done, timeout_s, f'response from {name}')
        return future.result()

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
        with self._cond:
            return [m for ts, m in self.messages if ts >= t]

    def wait_for(self, predicate: Callable[[Any], bool], timeout_s: float,
                 what: str = 'message', after: float = -math.inf) -> Any:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for ts, msg in self.messages:
                    if ts >= after and predicate(msg):
                        return msg
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise WaitTimeout(f'timed out after {timeout_s:.1f} s waiting for {what} '
                                      f'({len(self.messages)} messages seen)')
                self._cond.wait(min(remaining, 0.05))
