"""The fault matrix on the whole simulated stack (`fault_matrix.py` has the rows and how each
is measured): for each fault, the robot stopped within the row's time (ground truth), the grasp
never released on a moving base, the result naming the cause with the phase it happened in,
and the trial's bag readable by both independent readers."""

from __future__ import annotations

import pytest
from fault_matrix import ROWS, run_row

pytestmark = pytest.mark.system


@pytest.mark.parametrize('row', ROWS, ids=[r.name.replace(' ', '_') for r in ROWS])
def test_fault(procs, probe, tmp_path, row):
    fig = run_row(procs, probe, tmp_path, row)
    print(fig)
    assert fig.outcome == 'aborted' and fig.reason.startswith(row.cause), fig
    assert fig.aborted_in == row.phase, fig
    assert fig.stopped_after_s is not None and fig.stopped_after_s <= row.stopped_within_s, fig
    assert fig.grasp_held_until_stopped, fig
    if row.released:
        assert fig.released_at_mps, f'the magnet was never released: {fig}'
    else:
        assert not fig.released_at_mps, fig
        assert 'gripper' in fig.unresolved or 'magnet' in fig.unresolved, fig
    assert fig.bag.startswith('readable'), fig
