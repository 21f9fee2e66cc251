"""Start and end ROS processes the safe way; shared by the test harness and door_trials demo.

- `allocate_domain()` hands each run a ROS_DOMAIN_ID nobody else on this machine holds (an
  flock'ed file per id), so parallel runs never cross-talk.
- `ProcessGroup` starts executables from `<workspace>/install/<pkg>/lib/<pkg>/` with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and that domain, captures each one's output to a log
  file, and ends every process by its PID (SIGINT, then SIGTERM, then SIGKILL).
- `interrupts_raise()` / `interrupts_held()` make SIGINT and SIGTERM end a launcher through its
  `finally` blocks, and keep a second signal from cutting the clean-up short.

ROS-free: nothing here imports rclpy.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

_LOCK_DIR = Path(tempfile.gettempdir()) / 'atrv-ros-domains'
# Fast DDS computes ports from the domain id; ids above 101 collide with ephemeral ports.
_DOMAIN_RANGE = range(20, 100)


def find_install_dir(start: Path | None = None) -> Path:
    """The colcon install space this code runs from (COLCON_PREFIX_PATH, else by walking up)."""
    for prefix in os.environ.get('COLCON_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'setup.bash').exists():
            return Path(prefix)
    here = (start or Path(__file__)).resolve()
    for parent in here.parents:
        if (parent / 'ros2_ws' / 'install').is_dir():
            return parent / 'ros2_ws' / 'install'
        if parent.name == 'install' and (parent / 'setup.bash').exists():
            return parent
    raise FileNotFoundError('no colcon install space found: run `make setup` first')


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextmanager
def interrupts_raise() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread while inside, so whoever
    started processes reaches the `finally` that ends them (SIGTERM's default would not)."""
    previous = {sig: signal.signal(sig, _raise_interrupt) for sig in _STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def interrupts_held() -> Iterator[list[int]]:
    """Record SIGINT/SIGTERM instead of acting on them while inside (the clean-up itself must
    not be interrupted); the yielded list holds the signals that arrived."""
    arrived: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: arrived.append(signum))
                for sig in _STOP_SIGNALS}
    try:
        yield arrived
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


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


def executable(package: str, name: str, install: Path | None = None) -> Path:
    path = (install or find_install_dir()) / package / 'lib' / package / name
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

    def __init__(self, domain_id: int, log_dir: Path, *, install: Path | None = None,
                 cwd: Path | None = None) -> None:
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.install = install or find_install_dir()
        self.cwd = cwd
        self.procs: list[ManagedProcess] = []

    def start(self, package: str, name: str, *, params_file: Path | str | None = None,
              ros_args: Iterable[str] = (), args: Iterable[str] = (), node_name: str | None = None,
              env: dict[str, str] | None = None) -> ManagedProcess:
        """Start `ros2 run package name [args] --ros-args [--params-file F] [ros_args]`."""
        cmd = [str(executable(package, name, self.install)), *args]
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
                                 cwd=self.cwd)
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
