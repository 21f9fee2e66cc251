#!/usr/bin/env python3
"""The fault matrix's figures: for each row of tests/fault_matrix.py (a fault injected into the
whole simulated stack, the robot placed at the grasp, the trial started from it), the time from
the injection to the base at rest (ground truth), whether the grasp was held until then, the
result's reason and the bag's readability. One stack per row, real processes in a domain of
their own, ended by PID. Prints figures; asserts nothing.

    python bench/bench_fault_matrix.py [--rows 'base_bridge SIGKILL' ...] [--repeats 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'tests'))

from fault_matrix import ROWS, RowFigures, run_row  # noqa: E402

from rosharness import INSTALL, ProcessGroup, RosProbe, allocate_domain  # noqa: E402


def one_row(row, out: Path) -> RowFigures | str:
    lease = allocate_domain()
    procs = ProcessGroup(lease.domain_id, out, install=INSTALL, cwd=REPO)
    probe = RosProbe(lease.domain_id, name='bench_fault_matrix')
    try:
        return run_row(procs, probe, out, row)
    except Exception as exc:  # a row that fails is a figure too: say how
        traceback.print_exc()
        return f'{type(exc).__name__}: {str(exc).splitlines()[0][:160]}'
    finally:
        probe.close()
        procs.stop_all()
        lease.release()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rows', nargs='*', default=[r.name for r in ROWS],
                        help='row names (default: all)')
    parser.add_argument('--repeats', type=int, default=1)
    args = parser.parse_args()
    rows = [r for r in ROWS if r.name in args.rows]
    results: list[tuple[str, RowFigures | str]] = []
    with tempfile.TemporaryDirectory(prefix='bench_fault_matrix_') as tmp:
        for i, row in enumerate(rows * args.repeats):
            out = Path(tmp) / f'{i:02d}'
            out.mkdir()
            results.append((row.name, one_row(row, out)))
    print()
    print('| fault | phase | base at rest after | grasp held until stopped | outcome: reason '
          '| bag |')
    print('|---|---|---|---|---|---|')
    for name, fig in results:
        if isinstance(fig, str):
            print(f'| {name} | | | | failed: {fig} | |')
            continue
        stopped = 'not within the wait' if fig.stopped_after_s is None \
            else f'{fig.stopped_after_s:.2f} s'
        grasp = ('yes' if fig.grasp_held_until_stopped else 'NO') + (
            f' (released at {", ".join(f"{v:.3f}" for v in fig.released_at_mps)} m/s)'
            if fig.released_at_mps else ' (never released)')
        reason = fig.reason if len(fig.reason) < 110 else fig.reason[:107] + '...'
        print(f'| {name} | {fig.aborted_in or fig.phase} | {stopped} | {grasp} | '
              f'{fig.outcome}: {reason} | {fig.bag} |')
        if fig.before_start:
            print(f'| (before the trial) start under the teleop hold | idle | | | refused: '
                  f'{fig.before_start} | |')


if __name__ == '__main__':
    main()
