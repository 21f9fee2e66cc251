"""TrialControl (when a trial file opens and closes) and the recorder's helpers, ROS-free."""

import re

import pytest

from atrv_recorder import recording
from atrv_recorder.recording import START, STOP, TrialControl


def test_trial_control_follows_phases_with_a_tail():
    c = TrialControl(tail_s=1.0)
    assert c.on_phase('idle', 0.0) == []
    assert c.on_phase('approach', 1.0) == [START]
    assert c.on_phase('grasp', 2.0) == []
    assert c.on_phase('done', 3.0) == []
    c.on_result(3.0)
    assert c.poll(3.5) == [] and c.poll(4.0) == [STOP]
    assert c.on_phase('approach', 5.0) == [START]
    assert c.on_phase('aborted', 6.0) == []
    assert c.on_phase('approach', 6.5) == [STOP, START]  # new trial within the tail
    assert c.on_phase('idle', 7.0) == [] and c.poll(8.0) == [STOP]  # idle without done


def test_trial_control_manual_recordings_ignore_phases():
    c = TrialControl(tail_s=0.0)
    assert c.on_manual_stop() == []
    assert c.on_manual_start() == [START]
    assert c.on_phase('done', 1.0) == [] and c.poll(100.0) == []
    assert c.on_manual_start() == [STOP, START]
    assert c.on_manual_stop() == [STOP]
    off = TrialControl(follow_phases=False)
    assert off.on_phase('approach', 0.0) == [] and not off.recording


def test_trial_control_records_a_trial_whose_middle_phases_were_overwritten():
    """idle then straight to aborted: the latched depth-1 history dropped the phases between."""
    control = TrialControl(tail_s=1.0)
    assert control.on_phase('idle', 0.0) == []
    assert control.on_phase('aborted', 1.0) == [START]
    control.on_result(1.0)
    assert control.poll(1.5) == []
    assert control.poll(2.0) == [STOP]


def test_trial_control_ignores_a_finished_trial_seen_on_joining():
    control = TrialControl(tail_s=1.0)
    assert control.on_phase('done', 0.0) == []
    assert control.poll(5.0) == [] and not control.recording
    assert control.on_phase('approach', 6.0) == [START]     # the next trial is recorded


def test_trial_control_keeps_the_file_open_for_an_abort_result_after_its_clean_up():
    """An abort publishes its phase first and its result after the clean-up (seconds later):
    the file must not close in between, or the outcome metadata is lost."""
    c = TrialControl(tail_s=1.0, result_wait_s=30.0)
    assert c.on_phase('approach', 0.0) == [START]
    assert c.on_phase('aborted', 10.0) == []
    assert c.poll(11.5) == [] and c.poll(17.9) == []     # still waiting for the result
    c.on_result(18.0)
    assert c.poll(18.5) == [] and c.poll(19.0) == [STOP]
    # a result that never comes: closed after result_wait_s, nothing recorded forever
    assert c.on_phase('approach', 30.0) == [START]
    assert c.on_phase('aborted', 31.0) == []
    assert c.poll(60.9) == [] and c.poll(61.0) == [STOP]
    # done with its result first (same tick, either order): only the tail
    assert c.on_phase('approach', 70.0) == [START]
    c.on_result(75.0)
    assert c.on_phase('done', 75.0) == [] and c.poll(76.0) == [STOP]


def test_helpers_parse_and_name_and_reject_bad_input():
    assert recording.parse_key_values(['a=1', ' b = x=y ']) == {'a': '1', 'b': 'x=y'}
    for bad in ('nokey', ' =value'):
        with pytest.raises(ValueError, match=re.escape(repr(bad))):
            recording.parse_key_values([bad])
    md = recording.outcome_metadata(2, 'door_opener', 'stuck', [('reason', 'timeout')])
    assert md == {'reason': 'timeout', 'outcome': 'unknown', 'status_level': '2',
                  'status_name': 'door_opener', 'status_message': 'stuck'}
    assert re.fullmatch(r'trial_\d{8}-\d{6}_007\.mcap', recording.trial_file_name('trial', 0.0, 7))


def test_recorder_health_says_recording_idle_or_error_with_file_and_count():
    idle = recording.RecorderHealth()
    assert (idle.state, idle.level, idle.message) == ('idle', 0, 'idle')
    busy = recording.RecorderHealth(file='/bags/t.mcap', messages_written=42)
    assert (busy.state, busy.level, busy.message) == ('recording', 0, 'recording')
    assert busy.values() == {'state': 'recording', 'file': '/bags/t.mcap',
                             'messages_written': 42, 'last_error': ''}
    failed = recording.RecorderHealth(file='/bags/t.mcap', messages_written=42,
                                      error='write failed: ENOSPC')
    assert (failed.state, failed.level) == ('error', 2)
    assert failed.message == 'error: write failed: ENOSPC'
    assert recording.RecorderHealth(error='cannot create /x').state == 'error'
