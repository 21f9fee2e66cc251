"""BehaviorWatch: when door_opener's silence in a trial latches the e-stop (ROS-free)."""

import ast
from pathlib import Path

import pytest

import door_opening_behavior
from atrv_bringup.behavior_watch import (
    BEHAVIOR_STATUS_PERIOD_S,
    LEVEL_ERROR,
    LEVEL_OK,
    LEVEL_WARN,
    PARAMS,
    BehaviorWatch,
)


def heard_every(watch: BehaviorWatch, phase: str, t0: float, t1: float,
                period_s: float = 0.5, poll_s: float = 0.1) -> None:
    """door_opener's 2 Hz status from t0 to t1, with the watchdog polling; none may trip."""
    t, next_status = t0, t0
    while t <= t1 + 1e-9:
        if t >= next_status - 1e-9:
            watch.on_status(phase, t)
            next_status += period_s
        assert watch.poll(t) is None, t
        t += poll_s


def silent_until_trip(watch: BehaviorWatch, t0: float, poll_s: float = 0.1):
    t = t0
    while t < t0 + 10.0:
        t += poll_s
        trip = watch.poll(t)
        if trip is not None:
            return t, trip
    raise AssertionError('no trip')


def test_death_mid_drive_trips_once_after_the_timeout_and_names_the_phase():
    w = BehaviorWatch(1.0)
    w.on_phase('idle', 0.0)
    heard_every(w, 'idle', 0.0, 2.0)
    w.on_phase('drive_away', 2.05)
    heard_every(w, 'drive_away', 2.1, 5.0)
    assert w.trial_active
    last_heard = w.last_heard_s
    t, trip = silent_until_trip(w, 5.0)
    assert 1.0 < t - last_heard <= 1.0 + 0.1 + 1e-9
    assert trip.phase == 'drive_away'
    assert trip.message == 'door_opener lost in phase drive_away; e-stop latched'
    assert w.poll(t + 0.1) is None and w.trips == 1  # once
    level, message, values = w.report(t + 0.2)
    assert level == LEVEL_ERROR and message == trip.message
    assert values['lost_in_phase'] == 'drive_away' and values['tripped'] is True


@pytest.mark.parametrize('phase', ['idle', 'done'])
def test_silence_outside_a_trial_never_trips(phase):
    w = BehaviorWatch(1.0)
    w.on_phase(phase, 0.0)
    t = 0.0
    for _ in range(100):
        t += 0.1
        assert w.poll(t) is None
    level, message, _ = w.report(t)
    assert level == LEVEL_WARN and 'silent' in message


def test_never_heard_is_not_a_trial():
    w = BehaviorWatch(1.0)
    for k in range(50):
        assert w.poll(0.1 * k) is None
    assert w.report(5.0)[:2] == (LEVEL_WARN, 'door_opener not heard yet')


def test_an_abort_is_watched_until_its_result():
    w = BehaviorWatch(1.0)
    w.on_phase('grasp', 0.0)
    w.on_phase('aborted', 0.5)
    assert w.trial_active  # the clean-up (release, re-engage) runs in 'aborted'
    w.on_result(1.0)
    assert not w.trial_active
    t = 1.0
    for _ in range(30):
        t += 0.1
        assert w.poll(t) is None
    # dying during the clean-up trips
    w2 = BehaviorWatch(1.0)
    w2.on_phase('drive_away', 0.0)
    w2.on_phase('aborted', 0.2)
    assert silent_until_trip(w2, 0.2)[1].phase == 'aborted'


def test_an_abort_only_latched_to_us_is_over():
    """Started after the abort: its result may have come first; the trial is not ours."""
    w = BehaviorWatch(1.0)
    w.on_phase('aborted', 0.0)
    assert not w.trial_active


def test_the_status_phase_alone_starts_the_watch():
    w = BehaviorWatch(1.0)
    w.on_status('approach', 0.0)
    assert w.phase == 'approach' and w.trial_active
    assert silent_until_trip(w, 0.0)[1].phase == 'approach'


def test_our_own_stall_gives_door_opener_the_timeout_afresh():
    w = BehaviorWatch(1.0)
    w.on_phase('drive_away', 0.0)
    assert w.poll(0.1) is None
    # we were stalled 3 s (door_opener's statuses wait in our queue): no trip on that poll
    assert w.poll(3.1) is None
    w.on_status('drive_away', 3.15)
    assert w.poll(3.2) is None
    t, trip = silent_until_trip(w, 3.2)
    assert t - 3.15 == pytest.approx(1.0, abs=0.11) and trip.phase == 'drive_away'


def test_a_released_e_stop_clears_the_trip_and_a_new_trial_is_watched_again():
    w = BehaviorWatch(1.0)
    w.on_phase('drive_away', 0.0)
    t, _ = silent_until_trip(w, 0.0)
    w.on_e_stop(True)
    assert w.report(t)[0] == LEVEL_ERROR
    w.on_phase('idle', t + 1.0)       # door_opener restarted
    assert w.report(t + 1.0)[0] == LEVEL_ERROR  # the e-stop is still latched
    w.on_e_stop(False)
    level, message, values = w.report(t + 1.1)
    assert level == LEVEL_OK and message == 'watching door_opener (phase idle)'
    assert values['trips'] == 1 and values['lost_in_phase'] == ''
    w.on_phase('release', t + 2.0)
    assert silent_until_trip(w, t + 2.0)[1].phase == 'release'
    assert w.trips == 2


def test_timeout_must_be_positive():
    with pytest.raises(ValueError, match='liveness_timeout_s'):
        BehaviorWatch(0.0)


def test_the_watchdog_knows_door_opener_s_status_period():
    """door_opener's own constant (read from its source: the node module needs rclpy)."""
    source = Path(door_opening_behavior.__file__).with_name('door_opener_node.py').read_text()
    values = [n.value.value for n in ast.walk(ast.parse(source)) if isinstance(n, ast.Assign)
              and any(getattr(t, 'id', '') == 'STATUS_PERIOD_S' for t in n.targets)]
    assert values == [BEHAVIOR_STATUS_PERIOD_S]
    timeout = next(p for p in PARAMS if p.name == 'liveness_timeout_s')
    assert timeout.min > BEHAVIOR_STATUS_PERIOD_S and timeout.default >= 2 * values[0]
