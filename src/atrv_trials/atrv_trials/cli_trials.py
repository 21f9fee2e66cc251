"""door_trials demo | sweep | analyze: run trials on the simulated stack and read their bags.

Exit status: 0 only when every trial succeeded (analyze: when every bag was read); 1 when a
trial ran but did not succeed, or door_opener refused to start it (the sweep records such a
pose as not run and goes on); 2 when a part of the stack failed (the message names it); 130
when SIGINT or SIGTERM ended the run (the stack's processes are stopped first).
"""

from __future__ import annotations

import argparse
import functools
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from atrv_common.config_files import config_file
from atrv_recorder.recording import TERMINAL_PHASES
from atrv_trials import analysis
from atrv_trials.paper_procedure_cli import add_paper_procedure_arguments, cmd_sweep_paper
from atrv_trials.processes import interrupts_held, interrupts_raise
from atrv_trials.progress import Progress
from atrv_trials.trial_stack import (
    START,
    START_FROM_GRASP,
    SimStack,
    StackError,
    sim_at_grasp,
    stack_parameters,
)
from door_opening_behavior.opener_params import (
    COURSE_CORRECTION,
    GAMMA,
    OBJECT_PROFILE,
    THETA3_0,
)
from door_opening_behavior.planner import PAPER_ANGLES_RAD

EXIT_OK, EXIT_TRIAL_FAILED, EXIT_STACK_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 130
# door_opener's abort clean-up (10 s) + the recorder's tail, with room to spare
RECORDER_CLOSE_TIMEOUT_S = 45.0


def register(subparsers) -> None:
    p = subparsers.add_parser('analyze', help='per-trial metrics table (markdown + CSV) and '
                                              'angle plots from trial bags')
    p.add_argument('bags', nargs='+', type=Path, metavar='BAG')
    p.add_argument('--out', type=Path, default=Path('trial_report'),
                   help='directory for trials.md, trials.csv and the PNGs')
    p.add_argument('--threshold-deg', type=float, default=None,
                   help='door angle counted as success, if the bag does not say')
    p.add_argument('--no-plots', action='store_true',
                   help='no angle plots, replay GIFs or key-moment pictures')
    p.add_argument('--replay', action='store_true',
                   help='also write each bag\'s replay copy with /tf and /tf_static '
                        '(<bag>_replay.mcap, for Foxglove or RViz)')
    p.set_defaults(func=cmd_analyze)

    for name, func, text in (
            ('demo', cmd_demo, 'the whole simulated stack opening the human door, one trial'),
            ('sweep', cmd_sweep, "the paper's 16 trials (theta3(0) x gamma) for one object")):
        p = subparsers.add_parser(name, help=text)
        p.add_argument('--door', default='human' if name == 'demo' else None,
                       help='object name from config/doors.yaml' + (
                           ' (required; --procedure paper: default all four of the paper)'
                           if name == 'sweep' else ''))
        p.add_argument('--out', type=Path, default=None,
                       help='directory for bags, logs, plots (default trials/<name>-<time>)')
        p.add_argument('--trial-timeout-s', type=float, default=120.0)
        p.add_argument('--startup-timeout-s', type=float, default=30.0)
        p.add_argument('--install', type=Path, default=None,
                       help='colcon install space to run from (default: this one)')
        p.add_argument('--params-file', type=Path, default=None,
                       help='ROS params for every part (default config/sim.yaml)')
        p.add_argument('-p', '--param', action='append', default=[], metavar='PART:NAME:=VALUE',
                       help='override one parameter of one part, e.g. door_opener:gamma:=0.5')
        if name == 'sweep':
            p.add_argument('--course-corrected', action='store_true',
                           help='run the grid a second time with course correction on')
            p.add_argument('--corrected-only', action='store_true',
                           help='run only the course-corrected grid (no straight one)')
            p.add_argument('--auto-course', action='store_true',
                           help="run the grid as door_opener's default drives it "
                                '(course_correction auto: each pose corrected where that '
                                'helps, if the profile allows it)')
            p.add_argument('--table', type=Path, default=None,
                           help='also write the markdown table here (e.g. docs/sweep-human.md)')
            p.add_argument('--no-plots', action='store_true',
                           help='no small-multiples sheet of the poses')
            p.add_argument('--stack-attempts', type=_at_least_one, default=2, metavar='N',
                           help='fresh stacks to try for a pose whose stack fails (to come '
                                'up, or mid-trial) before the sweep gives up (default 2)')
            p.add_argument('--from-grasp', action='store_true',
                           help='start each pose with the simulated robot on the handle '
                                '(sim_world start_mode grasp) through '
                                '/door_opening/start_from_grasp: the drive-away alone, without '
                                "the approach and its odometry's error")
            p.add_argument('--tabulate', type=Path, default=None, metavar='DIR',
                           help='run nothing: make the tables from the bags of an earlier '
                                'sweep in DIR (give the same --door and -p as that sweep)')
            add_paper_procedure_arguments(p)
        p.set_defaults(func=func)


# ---- analyze --------------------------------------------------------------------------------
def cmd_analyze(args) -> int:
    missing = [b for b in args.bags if not b.is_file()]
    if missing:
        print('no such bag: ' + ', '.join(map(str, missing)), file=sys.stderr)
        return EXIT_STACK_FAILED
    threshold = math.radians(args.threshold_deg) if args.threshold_deg is not None else None
    progress = Progress(len(args.bags))

    def bag_done(bag: Path) -> None:
        progress.step()
        print(f'{progress.bar()}  {bag.name}', file=sys.stderr, flush=True)
    report = analysis.analyze(args.bags, args.out, threshold_rad=threshold,
                              plots=not args.no_plots, replay=args.replay, progress=bag_done)
    print(report.markdown)
    print(f'table: {report.markdown_path}\ncsv:   {report.csv_path}')
    for png in report.plots:
        print(f'plot:  {png}')
    for copy in report.replays:
        print(f'replay: {copy}')
    return EXIT_OK


# ---- running trials -------------------------------------------------------------------------
class TrialRefused(StackError):
    """door_opener answered /door_opening/start with a refusal other than 'not ready' (e.g.
    no plan: the start pose cannot be reached): the stack works, the trial did not run."""

    def __init__(self, refusal: str) -> None:
        super().__init__('door_opener', f'refused to start the trial: {refusal}')
        self.refusal = refusal


@dataclass
class TrialRun:
    outcome: str
    bag: Path
    message: str


def parse_overrides(items: list[str]) -> dict[str, dict[str, object]]:
    """PART:NAME:=VALUE items; VALUE is read as YAML, as `ros2 run ... -p` would."""
    out: dict[str, dict[str, object]] = {}
    for item in items:
        part, sep, rest = item.partition(':')
        name, sep2, value = rest.partition(':=')
        if not (sep and sep2 and part and name):
            raise SystemExit(f'--param {item!r}: expected PART:NAME:=VALUE')
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            parsed = value
        out.setdefault(part, {})[name] = value if parsed is None else parsed
    return out


def _stamp() -> str:
    return time.strftime('%Y%m%d-%H%M%S')


def run_trial_on_fresh_stack(args, out_dir: Path, overrides: dict[str, dict[str, object]],
                             label: str) -> TrialRun:
    """Bring the stack up in its own domain, run one trial, bring it down. Raises StackError."""
    from atrv_trials.trial_runner import TrialRunner

    params_file = args.params_file or config_file('sim.yaml')
    parts_overrides = {k: dict(v) for k, v in overrides.items()}
    parts_overrides.setdefault('trial_recorder', {})['output_dir'] = str(out_dir)
    try:
        parts_overrides = stack_parameters(params_file, parts_overrides,
                                           out_dir / 'dev' / label)
    except ValueError as exc:   # ParameterError is one: it names the parameter
        raise StackError('configuration', str(exc)) from exc
    stack = SimStack(log_dir=out_dir / 'logs' / label, params_file=params_file,
                     overrides=parts_overrides, install=args.install, cwd=Path.cwd(),
                     startup_timeout_s=args.startup_timeout_s)
    runner = None
    try:
        domain = stack.allocate()
        print(f'[{label}] ROS_DOMAIN_ID {domain}, logs in {stack.log_dir}', flush=True)
        runner = TrialRunner(domain)
        stack.start(runner.is_up, runner.startup,
                    progress=lambda text: print(f'[{label}] {text}', flush=True))
        return _follow_trial(stack, runner, args.trial_timeout_s, label,
                             ready_timeout_s=args.startup_timeout_s,
                             service=START_FROM_GRASP if getattr(args, 'from_grasp', False)
                             else START)
    finally:
        with interrupts_held():
            try:
                if runner is not None:
                    runner.close()
            finally:
                stack.stop()


def _follow_trial(stack: SimStack, runner, timeout_s: float, label: str,
                  ready_timeout_s: float = 30.0, service: str = START) -> TrialRun:
    seen_phases = len(runner.phase_history)
    seen_recordings = len(runner.recording_history)
    # door_opener refuses with 'not ready: ...' until odometry flows and the arm driver has
    # homed (joints known, clutches engaged): wait for that, bounded.
    ready_deadline = time.monotonic() + ready_timeout_s
    while not runner.recorder_follows_phases():
        stack.check_alive()
        if time.monotonic() > ready_deadline:
            raise StackError('trial_recorder', 'never reported the current phase: its '
                             '/door_opening/phase subscription did not match in time')
        time.sleep(0.1)
    said = ''

    def waiting(message: str) -> None:
        nonlocal said
        stack.check_alive()
        if message != said:
            print(f'[{label}] waiting: {message}', flush=True)
            said = message
    stack.check_alive()
    ok, message = runner.start_trial_when_ready(max(0.0, ready_deadline - time.monotonic()),
                                                waiting, service=service)
    if not ok:
        raise TrialRefused(message)
    t0 = time.monotonic()
    print(f'[{label}] trial started: {message}', flush=True)
    last_line, last_print = '', 0.0
    while True:
        stack.check_alive()
        phase, angle = runner.snapshot()
        since = runner.phase_history[seen_phases:]
        elapsed = time.monotonic() - t0
        angle_text = '   n/a' if angle is None else f'{math.degrees(angle):6.1f}'
        line = f'phase {phase or "?":<13} door {angle_text} deg'
        if line != last_line or elapsed - last_print > 2.0:
            print(f'[{label}] {elapsed:6.1f} s  {line}', flush=True)
            last_line, last_print = line, elapsed
        if any(p not in TERMINAL_PHASES and p != 'idle' for p in since) and \
                phase in TERMINAL_PHASES:
            break
        if elapsed > timeout_s:
            raise StackError('door_opener', f'trial did not finish within {timeout_s:.0f} s '
                                            f'(last phase {phase!r})')
        time.sleep(0.1)
    # the result is latched by the behavior (an abort's comes after its clean-up); the
    # recorder closes its file a short tail after it
    deadline = time.monotonic() + RECORDER_CLOSE_TIMEOUT_S
    bag = None
    while time.monotonic() < deadline:
        stack.check_alive()
        recordings = runner.recording_history[seen_recordings:]
        paths = [r for r in recordings if r]
        if paths and recordings[-1] == '' and runner.result_stamp > t0:
            bag = Path(paths[0])
            break
        time.sleep(0.1)
    if bag is None:
        raise StackError('trial_recorder', 'did not close a trial file within '
                                           f'{RECORDER_CLOSE_TIMEOUT_S:.0f} s of the end')
    result = runner.result
    values = {kv.key: kv.value for kv in result.values} if result is not None else {}
    return TrialRun(values.get('outcome', phase or 'unknown'), bag, result.message
                    if result is not None else '')


def _stack_failed(exc: StackError) -> int:
    print(f'\nFAILED: {exc.part}: {exc.reason}', file=sys.stderr)
    if exc.log_tail:
        print(f'--- last lines of {exc.part} ---\n{exc.log_tail}', file=sys.stderr)
    return EXIT_STACK_FAILED


def _stops_stack_on_signal(command):
    """SIGINT/SIGTERM end the command through run_trial_on_fresh_stack's clean-up."""
    @functools.wraps(command)
    def run(args) -> int:
        try:
            with interrupts_raise():
                return command(args)
        except KeyboardInterrupt as exc:
            print(f'\ninterrupted ({exc or "SIGINT"}): the stack was stopped', file=sys.stderr)
            return EXIT_INTERRUPTED
    return run


@_stops_stack_on_signal
def cmd_demo(args) -> int:
    out = args.out or Path('trials') / f'demo-{_stamp()}'
    overrides: dict[str, dict[str, object]] = parse_overrides(args.param)
    if args.door:
        overrides.setdefault('door_opener', {}).setdefault(OBJECT_PROFILE, args.door)
    try:
        run = run_trial_on_fresh_stack(args, out, overrides, 'demo')
    except TrialRefused as exc:
        print(f'\nnot run: door_opener refused the trial: {exc.refusal}', file=sys.stderr)
        return EXIT_TRIAL_FAILED
    except StackError as exc:
        return _stack_failed(exc)
    report = analysis.analyze([run.bag], out)
    print('\n' + report.markdown)
    print(f'outcome: {run.outcome}  {run.message}')
    print(f'bag:     {run.bag}')
    for png in report.plots:
        print(f'plot:    {png}')
    print(f'table:   {report.markdown_path}')
    return EXIT_OK if run.outcome == 'success' else EXIT_TRIAL_FAILED


def sweep_command(args) -> str:
    """The command line that regenerates this sweep's table (without run-local paths)."""
    words = ['door_trials', 'sweep', '--door', args.door]
    if args.params_file:
        words += ['--params-file', str(args.params_file)]
    for item in args.param:
        words += ['-p', item]
    if getattr(args, 'auto_course', False):
        words.append('--auto-course')
    elif args.corrected_only:
        words.append('--corrected-only')
    elif args.course_corrected:
        words.append('--course-corrected')
    if getattr(args, 'from_grasp', False):
        words.append('--from-grasp')
    return ' '.join(shlex.quote(w) for w in words)


def sweep_object(door: str, opener: dict[str, object]):
    """(object profile, robot profile) from the files door_opener is given."""
    from atrv_common.profiles import load_objects
    from door_opening_behavior import kinematics

    objects = load_objects(config_file('doors.yaml', opener.get('doors_file') or None))
    if door not in objects:
        raise ValueError(f'unknown object {door!r}; known: {", ".join(objects)}')
    return objects[door], kinematics.load_robot(
        config_file('robot.yaml', opener.get('robot_file') or None))


def model_reference(profile, model, robot, *, guarded: bool = True) -> analysis.ModelReference:
    """The kinematic model's verdicts (straight, course-corrected, and with `guarded`
    course-corrected under door_opener's guards where the base can reach the grasp, about a
    second a pose) on the paper's 16 poses and its straight-drive opening; `model` is
    `profile`'s. Poses are the object's own (a left-hinged door's mirrored, as door_opener takes
    and reports them)."""
    from door_opening_behavior import corrected, kinematics
    from door_opening_behavior.approach import Pose2D
    from door_opening_behavior.door_estimator import (
        guarded_drive,
        straight_end_from_grasp,
        unreachable_reason,
    )
    from door_opening_behavior.hinge import hinge_mirror

    mirror = hinge_mirror(profile)
    canonical = mirror.robot(robot)
    rows = corrected.compare_paper_poses(model)

    def key(theta3_0: float, gamma: float) -> analysis.PoseKey:
        return analysis.pose_key(mirror.angle(theta3_0), mirror.angle(gamma))

    def opening_after(theta3_0: float, gamma: float, travel_m: float) -> float | None:
        joints = model.opening_after(mirror.angle(theta3_0), mirror.angle(gamma), travel_m)
        return None if joints is None else joints[0]

    def short_of_real_limit(theta3_0: float, gamma: float, base: tuple[float, float, float],
                            travel_m: float) -> tuple[float, float] | None:
        t3, g = mirror.angle(theta3_0), mirror.angle(gamma)
        end = straight_end_from_grasp(model, canonical, t3, g,
                                      mirror.pose(Pose2D(*base)), math.pi)
        left = end - travel_m
        pred = model.predict_straight(t3, g)
        joints = model.opening_after(t3, g, max(0.0, pred.travel_m - max(0.0, left)))
        return None if joints is None else (left, pred.max_opening - joints[0])
    success = kinematics.success_threshold(profile)
    under_guards = {} if not guarded else {
        key(r.theta3_0_rad, r.gamma_rad):
            guarded_drive(profile, canonical, r.theta3_0_rad, r.gamma_rad).max_opening
            >= success - 1e-9
        for r in rows if not unreachable_reason(model, canonical, r.theta3_0_rad, r.gamma_rad)}
    return analysis.ModelReference(
        success,
        {key(r.theta3_0_rad, r.gamma_rad): bool(r.straight.success) for r in rows},
        {key(r.theta3_0_rad, r.gamma_rad): bool(r.corrected.success) for r in rows},
        opening_after, short_of_real_limit, under_guards)


def _finished_trials(folder: Path) -> dict[tuple[analysis.PoseKey, bool], analysis.Trial]:
    """The bags of an earlier sweep by (pose, course correction); the newest one wins."""
    found = {}
    for bag in sorted(folder.glob('*.mcap')):
        trial = analysis.load_trial(bag)
        pose = analysis.trial_pose(trial)
        if pose is None:
            print(f'{bag}: no start pose in its metadata, left out', file=sys.stderr)
            continue
        found[(analysis.pose_key(*pose), bool(analysis.trial_course_correction(trial)))] = trial
    return found


def _at_least_one(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be 1 or more, not {value}')
    return value


def _run_pose(args, out: Path, overrides: dict[str, dict[str, object]], label: str) -> TrialRun:
    """One pose's trial, on up to `--stack-attempts` fresh stacks: on a loaded machine a stack
    can fail to come up (or a part die) for reasons of the machine, not of the pose. A refusal
    is door_opener's answer about the pose and is not retried; the last failure is raised."""
    attempt = 1
    while True:
        try:
            return run_trial_on_fresh_stack(
                args, out, overrides, label if attempt == 1 else f'{label}-attempt{attempt}')
        except TrialRefused:
            raise
        except StackError as exc:
            if attempt >= args.stack_attempts:
                raise
            attempt += 1
            print(f'[{label}] stack failed ({exc.part}: {exc.reason}); trying a fresh stack '
                  f'(attempt {attempt} of {args.stack_attempts})', flush=True)


@_stops_stack_on_signal
def cmd_sweep(args) -> int:
    if args.procedure == 'paper':
        return cmd_sweep_paper(args)
    if not args.door:
        print('door_trials sweep: --door is required (but for --procedure paper)',
              file=sys.stderr)
        return EXIT_STACK_FAILED
    from door_opening_behavior.door_estimator import unreachable_reason
    from door_opening_behavior.hinge import hinge_mirror
    from door_opening_behavior.kinematics import model_for

    out = args.out or args.tabulate or Path('trials') / f'sweep-{args.door}-{_stamp()}'
    finished = _finished_trials(args.tabulate) if args.tabulate else None
    base = parse_overrides(args.param)
    try:
        profile, robot = sweep_object(args.door, base.get('door_opener', {}))
        mirror = hinge_mirror(profile)
    except (ValueError, OSError) as exc:
        return _stack_failed(StackError('configuration', str(exc)))
    model = model_for(profile, robot.arm)
    # the paper's poses in the object's own frame (mirrored for a left hinge)
    angles = [mirror.angle(a) for a in PAPER_ANGLES_RAD]
    entries: list[analysis.Trial | analysis.NotRun] = []
    courses = (('auto',) if args.auto_course else (True,) if args.corrected_only
               else (False, True) if args.course_corrected else (False,))
    progress = Progress(len(courses) * len(angles) ** 2)
    for course in courses:
        for theta3 in angles:
            for gamma in angles:
                label = (f'{"auto" if course == "auto" else "cc" if course else "straight"}'
                         f'-t{math.degrees(theta3):.0f}-g{math.degrees(gamma):.0f}')
                _print_progress(progress, label)
                overrides = {k: dict(v) for k, v in base.items()}
                overrides.setdefault('door_opener', {}).update({
                    OBJECT_PROFILE: args.door, THETA3_0: str(theta3), GAMMA: str(gamma),
                    COURSE_CORRECTION: course})
                if args.from_grasp:
                    for part, values in sim_at_grasp(theta3, gamma).items():
                        overrides.setdefault(part, {}).update(values)
                # door_opener would refuse it at start-up (a configuration error): no stack
                unreachable = unreachable_reason(model, mirror.robot(robot),
                                                 mirror.angle(theta3), mirror.angle(gamma))
                if unreachable:
                    print(f'[{label}] not run: cannot be reached: {unreachable}', flush=True)
                    entries.append(analysis.NotRun(theta3, gamma,
                                                   f'cannot be reached: {unreachable}',
                                                   course is True))
                    continue
                if finished is not None:
                    key = analysis.pose_key(theta3, gamma)
                    trial = (finished.get((key, course)) if course != 'auto'
                             else finished.get((key, True)) or finished.get((key, False)))
                    entries.append(trial if trial is not None else analysis.NotRun(
                        theta3, gamma, f'no bag for this pose in {args.tabulate}',
                        course is True))
                    continue
                try:
                    run = _run_pose(args, out, overrides, label)
                except TrialRefused as exc:
                    print(f'[{label}] not run: {exc.reason}', flush=True)
                    entries.append(analysis.NotRun(theta3, gamma, exc.refusal, course is True))
                    continue
                except StackError as exc:
                    return _stack_failed(exc)
                print(f'[{label}] outcome {run.outcome}: {run.bag}', flush=True)
                entries.append(analysis.load_trial(run.bag))
    reference = model_reference(profile, model, robot)
    table = analysis.sweep_markdown(args.door, entries, command=sweep_command(args),
                                    model=reference)
    out.mkdir(parents=True, exist_ok=True)
    (out / f'sweep-{args.door}.md').write_text(table)
    (out / f'sweep-{args.door}.csv').write_text(
        analysis.csv_text(analysis.sweep_rows(entries, reference)))
    if args.table:
        args.table.parent.mkdir(parents=True, exist_ok=True)
        args.table.write_text(table)
    print('\n' + table)
    print(f'tables in {out}')
    if not args.no_plots:
        from atrv_trials.replay_picture import sweep_sheet

        sheet = sweep_sheet(entries, out / f'sweep-{args.door}.png',
                            title=f'sweep: {args.door}')
        print(f'sheet:  {sheet}')
    return EXIT_OK


def _print_progress(progress: Progress, label: str) -> None:
    """One line before each pose of a sweep: its number, the time so far and left."""
    print(f'[{label}] {progress.line("pose")}', flush=True)
    progress.step()
