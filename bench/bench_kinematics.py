#!/usr/bin/env python3
"""Kinematics benchmarks: time for a full 1-deg success map (91 x 91 start poses) per object,
one course-corrector re-plan, a scalar prediction, and the corrected drive of the 16 paper poses.
Prints figures; asserts nothing (see BRIEF: benchmarks are never timed asserts)."""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from atrv_common.profiles import load_objects  # noqa: E402
from door_opening_behavior import corrected as C  # noqa: E402
from door_opening_behavior import kinematics as K  # noqa: E402
from door_opening_behavior import planner as P  # noqa: E402


def timed(func, repeat: int) -> tuple[float, float]:
    """(best, median) wall time in ms over `repeat` calls, after one warm-up call."""
    func()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        samples.append((time.perf_counter() - start) * 1e3)
    return min(samples), statistics.median(samples)


def main() -> None:
    objects = load_objects()
    robot = K.load_robot()
    print('door_opening_behavior kinematics benchmark (ms; best / median)')
    print(f'{"object":>8} {"1-deg map":>16} {"map+corridor":>16} {"plan(time)":>16} '
          f'{"re-plan (41 hd)":>16} {"predict 1":>14} {"16 corrected":>14}')
    step = math.radians(1.0)
    free = P.corridor(1.6)
    for name, profile in objects.items():
        model = K.model_for(profile, robot.arm)
        m_best, m_med = timed(lambda model=model: P.success_map(model, step), 30)
        c_best, c_med = timed(lambda model=model: P.success_map(model, step, free_space=free,
                                                               robot=robot), 10)
        p_best, p_med = timed(lambda model=model: P.plan(model, 'time'), 10)
        corrector = C.CourseCorrector(model)
        r_best, r_med = timed(lambda c=corrector: c.choose(0.2, 0.3, 0.5), 200)
        s_best, s_med = timed(lambda model=model: model.predict_straight(0.5, 0.7), 200)
        k_best, k_med = timed(lambda model=model: C.compare_paper_poses(model), 3)
        print(f'{name:>8} {m_best:7.2f} / {m_med:6.2f} {c_best:7.2f} / {c_med:6.2f} '
              f'{p_best:7.2f} / {p_med:6.2f} {r_best:7.3f} / {r_med:6.3f} '
              f'{s_best:6.3f} / {s_med:5.3f} {k_best:6.0f} / {k_med:5.0f}')
    print('target: a 1-deg map well under 50 ms so the planner can re-plan at 20 Hz')


if __name__ == '__main__':
    main()
