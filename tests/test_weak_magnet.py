"""Weak magnet on the full simulated stack (issue 7 acceptance): breakaway during drive_away.

sim_world (MuJoCo) + arm_driver + base_bridge + door_opener, real processes (tests/stack.py).
With `/sim/fault/weak_magnet` on before the start, the magnet's weld tears off the handle plate
once the door resists; the clutch pins stay retracted (solenoids energised) and /joint_states
is NaN for the free joints, so only the grasp-contact sensor (Firmata D4 ->
/arm/gripper/attached) can tell. The trial must abort with the breakaway as its reason, never
report success, and end with the base stopped and the clutches re-engaged.
"""

from __future__ import annotations

import math
import time

import pytest
from stack import SimStack
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool

from rosharness import latched_qos, wait_until

pytestmark = pytest.mark.system


def _truth(msg) -> dict[str, tuple[float, float]]:
    vel = list(msg.velocity) if len(msg.velocity) == len(msg.name) else [math.nan] * len(msg.name)
    return {n: (p, v) for n, p, v in zip(msg.name, msg.position, vel)}


def test_weak_magnet_breakaway_aborts_with_the_reason_and_ends_safe(procs, probe, tmp_path):
    stack = SimStack(procs, probe, tmp_path, object_profile='human').start()
    attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
    engaged = probe.subscribe('/arm/clutch/engaged', Bool, qos=latched_qos())
    events = probe.subscribe('/sim/events', String)
    reply = probe.call('/sim/fault/weak_magnet', SetBool, SetBool.Request(data=True),
                       timeout_s=10)
    assert reply.success, reply.message

    result = stack.run_trial(timeout_s=90)
    assert result['outcome'] != 'success', result
    assert result['outcome'] == 'aborted', result
    assert 'grasp lost (breakaway)' in result['reason'], result
    assert result['aborted_in'] == 'drive_away', result
    assert result['time_to_success_s'] == '', result
    assert any(m.data.startswith('breakaway') for m in events.since(stack.trial_started)), \
        'sim_world reported no breakaway'
    assert any(m.data is False for m in attached.since(stack.trial_started))

    # Ground truth: the base has stopped (and stays stopped), the clutches are engaged again.
    def base_at_rest() -> bool:
        msg = stack.truth.latest()
        t = _truth(msg)
        return all(abs(t[n][1]) < 0.02 for n in ('base_x', 'base_y') if math.isfinite(t[n][1]))
    wait_until(base_at_rest, 5.0, 'base at rest in ground truth')
    before = _truth(stack.truth.latest())
    t = time.monotonic()
    stack.truth.wait_for(lambda m: True, 5.0, 'more ground truth', after=t + 0.5)
    after = _truth(stack.truth.latest())
    moved = math.hypot(after['base_x'][0] - before['base_x'][0],
                       after['base_y'][0] - before['base_y'][0])
    assert moved < 0.01, f'base still moving: {moved:.3f} m in 0.5 s after the result'
    engaged.wait_for(lambda m: True, 5.0, '/arm/clutch/engaged')
    assert engaged.latest().data is True, 'clutches not re-engaged at the end'
    assert result['unresolved'] == '', result
