"""The whole simulated stack for acceptance tests: sim_world + arm_driver + base_bridge +
door_opener, each a real process on the test's domain, all from config/sim.yaml.

Startable once issues 3, 4 and 6 are merged (until then sim_world, arm_driver and base_bridge
are skeletons and a trial cannot run). Usage in a test:

    from stack import SimStack
    def test_human_door(procs, probe, tmp_path):
        stack = SimStack(procs, probe, tmp_path, object_profile='human').start()
        result = stack.run_trial(timeout_s=60)
        assert result['outcome'] == 'success'
        assert stack.ground_truth_max('door_hinge') >= stack.success_target()

Per-test device paths: every emulator gets `device_dir:=<tmp_path>/dev` and each driver its
port under it (CONTRACTS.md, "Device paths"); `extra` adds per-node -p overrides.
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from rosharness import CONFIG, latched_qos, wait_until


def _values(msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


class SimStack:
    NODES = (('atrv_sim', 'sim_world'), ('clutch_arm_driver', 'arm_driver'),
             ('atrv_base_bridge', 'base_bridge'), ('door_opening_behavior', 'door_opener'))

    def __init__(self, procs, probe, tmp_path: Path, *, object_profile: str = 'human',
                 door_opener: dict | None = None, extra: dict[str, dict] | None = None) -> None:
        self.procs, self.probe, self.tmp = procs, probe, Path(tmp_path)
        self.device_dir = self.tmp / 'dev'
        self.device_dir.mkdir(parents=True, exist_ok=True)
        self.object_profile = object_profile
        self.door_opener = dict(door_opener or {})
        self.extra = extra or {}
        self.params_file = self._write_params()

    def _write_params(self) -> Path:
        doc = yaml.safe_load((CONFIG / 'sim.yaml').read_text())
        opener = doc.setdefault('door_opener', {}).setdefault('ros__parameters', {})
        opener.update({'object_profile': self.object_profile,
                       'objects_file': str(CONFIG / 'doors.yaml'),
                       'robot_file': str(CONFIG / 'robot.yaml'), **self.door_opener})
        path = self.tmp / 'sim.yaml'
        path.write_text(yaml.safe_dump(doc))
        return path

    def _ros_args(self, exe: str) -> list[str]:
        args = []
        overrides = {'sim_world': {'device_dir': str(self.device_dir),
                                   'object_profile': self.object_profile}}.get(exe, {})
        overrides = {**overrides, **self.extra.get(exe, {})}
        for key, value in overrides.items():
            args += ['-p', f'{key}:={value}']
        return args

    def start(self, timeout_s: float = 30.0) -> SimStack:
        for pkg, exe in self.NODES:
            self.procs.start(pkg, exe, params_file=self.params_file, ros_args=self._ros_args(exe))
        for _, exe in self.NODES:
            self.probe.wait_for_node('/' + exe, timeout_s=timeout_s)
        self.phases = self.probe.subscribe('/door_opening/phase', String, latched_qos())
        self.results = self.probe.subscribe('/door_opening/result', DiagnosticStatus,
                                            latched_qos())
        self.truth = self.probe.subscribe('/sim/ground_truth', JointState)
        return self

    def run_trial(self, timeout_s: float = 60.0) -> dict[str, str]:
        t0 = time.monotonic()
        replies = []

        def accepted():
            replies.append(self.probe.call('/door_opening/start', Trigger, timeout_s=10))
            return replies[-1].success or 'not ready' not in replies[-1].message
        wait_until(accepted, 30.0, 'door_opener ready to start', poll_s=0.2)
        assert replies[-1].success, replies[-1].message
        msg = self.results.wait_for(lambda m: True, timeout_s, 'trial result', after=t0)
        self.trial_started = t0
        return _values(msg)

    def ground_truth_max(self, joint: str) -> float:
        best = float('-inf')
        for msg in self.truth.since(getattr(self, 'trial_started', 0.0)):
            if joint in msg.name:
                best = max(best, msg.position[list(msg.name).index(joint)])
        return best
