"""How long the top-down replay pictures and the replay copy take per trial (prints figures;
never asserts).

Given bags (`python bench/bench_replay_pictures.py BAG...`) it times those; with none it first
records one trial with `door_trials demo` (about a minute). Per bag, three runs of: reading the
bag, the GIF and the key-moment still (replay_picture), the replay copy with /tf (replay), and
the angle plot, with the machine's load average beside them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from atrv_trials import analysis
from atrv_trials.replay import write_replay
from atrv_trials.replay_picture import replay_pictures, trial_view

RUNS = 3


def demo_bag(folder: Path) -> Path:
    subprocess.run(['door_trials', 'demo', '--out', str(folder)], check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    bags = sorted(folder.glob('*.mcap'))
    if not bags:
        raise SystemExit('door_trials demo recorded no bag')
    return bags[0]


def time_bag(bag: Path, out: Path) -> None:
    for run in range(RUNS):
        t0 = time.monotonic()
        trial = analysis.load_trial(bag)
        view = trial_view(bag, trial)
        t1 = time.monotonic()
        pictures = replay_pictures(view, out)
        t2 = time.monotonic()
        write_replay(bag, out / f'{bag.stem}_replay.mcap')
        t3 = time.monotonic()
        analysis.plot_trial(trial, out / f'{bag.stem}_angles.png')
        t4 = time.monotonic()
        print(f'{bag.name} run {run + 1}: read {t1 - t0:.2f} s, GIF ({pictures.frames} frames, '
              f'{pictures.gif.stat().st_size // 1024} KiB) + still {t2 - t1:.2f} s, replay copy '
              f'{t3 - t2:.2f} s, angle plot {t4 - t3:.2f} s; load average '
              f'{os.getloadavg()[0]:.1f}', flush=True)


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory(prefix='bench_replay_') as folder:
        bags = [Path(a) for a in argv] or [demo_bag(Path(folder) / 'demo')]
        for bag in bags:
            time_bag(bag, Path(folder) / 'out')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
