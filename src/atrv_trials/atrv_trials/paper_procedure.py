"""The paper's physical procedure (its Section III) on the MuJoCo world, and its table (Fig. 7 /
Table 2 form), for every object and the 16 start poses.

Each case: the object shut, the arm at the grasp angles of (theta3(0), gamma), the platform on
its path angle, magnet on, pins out, then a slow straight drive until the grasp lets go or the
object stops (`sim_validation.straight_pull`, the world driven directly, no ROS). The achieved
opening is the largest one while the grasp still held, as the paper's simulation measured it
(after the release the object's own momentum carries it further; that is reported apart).

Marks: `*` the robot touched the object or the wall while pulling (such cases are left out of
the statistics, as in the paper's Table 2), `P` a premature release: the grasp let go while the
kinematics still had travel left (the paper's grey boxes). A pose whose base would overlap the
wall at the grasp, or where the magnet finds no plate, is not run and listed with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from atrv_common.profiles import ObjectProfile, RobotGeometry
from atrv_sim.world import PhysicsConfig
from atrv_trials.sim_validation import PAPER_SIM_DEVIATION_DEG, straight_pull
from door_opening_behavior.kinematics import DoorModel, DrawerModel, RobotProfile, model_for

PAPER_OBJECTS = ('cabinet', 'human', 'cage', 'drawer')
PAPER_SPEED_MPS = 0.02
# A release this much travel before the model's limit counts as premature (the world's
# stretched arm gives a few millimetres past the model's before the magnet lets go).
PREMATURE_TRAVEL_M = 0.01
# The paper gives no simulated drawer figure; the bound its model is held to here: about 4 % of
# the drawer's 57.8 cm travel (an arm nearly square to the slide makes the worst cases).
DRAWER_BOUND_M = 0.025


@dataclass(frozen=True)
class PaperCase:
    object_name: str
    kind: str                          # door | drawer
    theta3_0_rad: float
    gamma_rad: float
    predicted: float                   # rad (door) or m (drawer): the kinematic maximum
    limit: str                         # the model's limit reason
    predicted_travel_m: float
    achieved: float | None = None      # largest opening while the grasp held
    after_release: float | None = None
    travel_m: float = 0.0
    end: str = ''                      # breakaway, stall, travel, timeout
    contacts: tuple[str, ...] = ()     # 'door-arm', 'wall-base', ...
    peak_force_n: float = 0.0
    not_run: str = ''

    @property
    def error(self) -> float | None:
        return None if self.achieved is None else self.achieved - self.predicted

    @property
    def premature(self) -> bool:
        return (self.end == 'breakaway'
                and self.travel_m < self.predicted_travel_m - PREMATURE_TRAVEL_M)

    @property
    def collided(self) -> bool:
        return bool(self.contacts)


def _parts(collisions: set[tuple[str, str]]) -> tuple[str, ...]:
    return tuple(sorted(f'{env}-{robot}' for env, robot in collisions))


def _not_run_reason(collisions: set[tuple[str, str]], end: str) -> str:
    if end == 'no_grasp':
        return 'the magnet does not reach the plate at the grasp pose'
    what = sorted({env for env, _ in collisions})
    robot = sorted({part for _, part in collisions})
    return (f'the robot ({", ".join(robot)}) would overlap the {" and ".join(what)} at the '
            'grasp pose')


def run_case(robot: RobotGeometry, obj: ObjectProfile, model: DoorModel | DrawerModel,
             theta3_0_rad: float, gamma_rad: float, *, speed_mps: float = PAPER_SPEED_MPS,
             world=None) -> PaperCase:
    """One start pose through the procedure (`world`: a World of `obj` to reuse)."""
    pred = model.predict_straight(theta3_0_rad, gamma_rad)
    base = dict(object_name=obj.name, kind=model.kind, theta3_0_rad=theta3_0_rad,
                gamma_rad=gamma_rad, predicted=pred.max_opening, limit=pred.limit,
                predicted_travel_m=pred.travel_m)
    res = straight_pull(robot, obj, theta3_0_rad, gamma_rad, speed_mps=speed_mps,
                        accel_mps2=0.2, world=world)
    if res.start_collision or res.end_reason == 'no_grasp':
        return PaperCase(**base, not_run=_not_run_reason(res.collisions, res.end_reason))
    return PaperCase(**base, achieved=res.max_opening_attached, after_release=res.max_opening,
                     travel_m=res.travel_m, end=res.end_reason,
                     contacts=_parts(res.collisions), peak_force_n=res.peak_grasp_force_n)


def run_object(robot: RobotGeometry, obj: ObjectProfile, angles_rad: Sequence[float], *,
               speed_mps: float = PAPER_SPEED_MPS,
               progress: Callable[[PaperCase], None] | None = None) -> list[PaperCase]:
    """Every (theta3(0), gamma) of `angles_rad` x `angles_rad` on one world of `obj`."""
    from atrv_sim.world import World

    model = model_for(obj, RobotProfile.from_geometry(robot).arm)
    world = World(robot, obj)
    cases = []
    for theta3 in angles_rad:
        for gamma in angles_rad:
            case = run_case(robot, obj, model, theta3, gamma, speed_mps=speed_mps, world=world)
            cases.append(case)
            if progress is not None:
                progress(case)
    return cases


@dataclass(frozen=True)
class ErrorSummary:
    object_name: str
    unit: str
    count: int                 # collision-free cases
    max_abs: float
    std: float                 # population standard deviation of the signed error
    collided: int
    premature: int
    not_run: int
    paper_max: float | None    # the paper's Table 2 (doors), in deg
    paper_std: float | None


def _scale(case_kind: str) -> tuple[float, str]:
    return (180.0 / math.pi, 'deg') if case_kind == 'door' else (100.0, 'cm')


def summarize(cases: Sequence[PaperCase]) -> ErrorSummary:
    """Max |error| and its standard deviation over the collision-free cases of one object."""
    scale, unit = _scale(cases[0].kind)
    errors = [c.error * scale for c in cases if c.error is not None and not c.collided]
    if errors:
        mean = sum(errors) / len(errors)
        worst = max(abs(e) for e in errors)
        std = math.sqrt(sum((e - mean) ** 2 for e in errors) / len(errors))
    else:
        worst = std = math.nan
    paper = PAPER_SIM_DEVIATION_DEG.get(cases[0].object_name)
    return ErrorSummary(cases[0].object_name, unit, len(errors), worst, std,
                        sum(1 for c in cases if c.collided),
                        sum(1 for c in cases if c.premature and not c.collided),
                        sum(1 for c in cases if c.not_run),
                        paper[0] if paper else None, paper[1] if paper else None)


def _num(value: float | None, scale: float, digits: int = 2) -> str:
    return '' if value is None else f'{value * scale:.{digits}f}'


def summary_line(s: ErrorSummary) -> str:
    paper = (f' (bound {DRAWER_BOUND_M * 100:.1f} cm)' if s.paper_max is None else
             f" (the paper's Table 2: {s.paper_max:.1f} / {s.paper_std:.1f} deg)")
    return (f'- {s.object_name}: max |error| {s.max_abs:.2f} {s.unit}, std {s.std:.2f} {s.unit} '
            f'over {s.count} collision-free poses{paper}; {s.collided} with contact (*), '
            f'{s.premature} premature releases (P) among the collision-free, {s.not_run} not run')


_LEGEND = (
    '- predicted: the kinematic model\'s largest opening of the straight drive; limit: what '
    'ends it',
    '- achieved: the largest simulated opening while the grasp held; error = achieved - '
    'predicted',
    '- after release: the largest opening including what the object\'s momentum added',
    '- travel: the base\'s drive until the grasp let go or the object stopped (end)',
    '- marks: * the robot touched the object or the wall while pulling (left out of the '
    'statistics, as in the paper\'s Table 2); P the grasp let go more than '
    f'{PREMATURE_TRAVEL_M * 100:.0f} cm of travel before the model\'s limit (premature release)',
    '- not run: the base cannot take the start pose; the note says why',
)


def object_table(cases: Sequence[PaperCase]) -> str:
    scale, unit = _scale(cases[0].kind)
    head = (f'| theta3_0_deg | gamma_deg | predicted_{unit} | limit | achieved_{unit} | '
            f'error_{unit} | after_release_{unit} | travel_m | end | peak_force_n | marks | '
            'note |')
    lines = [head, '|' + '---|' * 12]
    for c in cases:
        marks = ('*' if c.collided else '') + ('P' if c.premature else '')
        note = c.not_run or ' '.join(c.contacts)
        ran = not c.not_run
        lines.append(
            f'| {math.degrees(c.theta3_0_rad):.0f} | {math.degrees(c.gamma_rad):.0f} | '
            f'{_num(c.predicted, scale)} | {c.limit} | {_num(c.achieved, scale)} | '
            f'{_num(c.error, scale)} | {_num(c.after_release, scale)} | '
            f'{f"{c.travel_m:.3f}" if ran else ""} | {c.end if ran else "not run"} | '
            f'{f"{c.peak_force_n:.0f}" if ran else ""} | {marks} | {note} |')
    return '\n'.join(lines)


def paper_markdown(results: dict[str, list[PaperCase]], *, command: str, speed_mps: float,
                   speed_check: str = '') -> str:
    lines = ["# The paper's procedure in the simulator", '',
             f'Generated by `{command}`.', '',
             f'Every object x the 16 start poses: magnet on, pins out, a straight drive at '
             f'{speed_mps} m/s until the grasp lets go or the object stops '
             '(`atrv_trials/paper_procedure.py`, the MuJoCo world driven directly).', '',
             *_LEGEND, '']
    if speed_check:
        lines += [speed_check, '']
    physics = PhysicsConfig()
    lines += [f'Much slower than this the simulated base cannot end the procedure as the paper\'s '
              f'did: its velocity servo ({physics.drive_gain_ns_per_m:.0f} N s/m) pushes with '
              f'at most {physics.drive_gain_ns_per_m * 0.01:.0f} N at 0.01 m/s, less than the '
              f"magnet's {physics.breakaway_force_n:.0f} N, so at the stretched arm the grasp "
              'need not let go and the base drags the object on.', '']
    lines += ['## Summary (collision-free poses)', '']
    lines += [summary_line(summarize(cases)) for cases in results.values()]
    for name, cases in results.items():
        lines += ['', f'## {name}', '', object_table(cases)]
    return '\n'.join(lines) + '\n'
