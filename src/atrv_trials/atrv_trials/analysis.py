"""Trial bags -> metrics, tables and plots (ROS-free; reads with mcap + mcap-ros2-support).

Per trial: outcome, maximum opening, time to success, duration. The door angle comes from the
simulator's ground truth (`door_hinge` on /sim/ground_truth) when present, else from the
behavior's estimate (/door_opening/door_angle); both are kept. Joint angles come from ground
truth when present (the driver reports NaN while a clutch is open), else /joint_states.
Angles are radians inside; degrees only in the table columns named *_deg and on plot axes.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
import re
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from atrv_recorder.mcap_writer import closed_cleanly, is_complete, read_metadata, recover

DOOR_JOINTS = ('door_hinge', 'drawer_slide')
ARM_JOINTS = ('base_yaw_joint', 'wrist_yaw_joint')  # theta4, theta3 in the paper
BASE_JOINTS = ('base_x', 'base_y', 'base_yaw')     # the simulator's base pose in the door frame
ANGLE_TOPICS = ('/door_opening/door_angle', '/sim/ground_truth', '/joint_states',
                '/door_opening/phase', '/sim/events')


@dataclass
class Series:
    t_s: list[float] = field(default_factory=list)
    value: list[float] = field(default_factory=list)

    def add(self, t_s: float, value: float) -> None:
        self.t_s.append(t_s)
        self.value.append(value)

@dataclass
class Trial:
    path: Path
    metadata: dict[str, dict[str, str]]
    complete: bool               # the recorder closed the file (not cut short)
    duration_s: float
    door_true: Series            # door_hinge (rad) or drawer_slide (m), from ground truth
    door_estimate: Series        # /door_opening/door_angle
    joints: dict[str, Series]    # name -> rad, ground truth preferred
    joint_source: str
    phases: list[tuple[float, str]]
    door_joint: str = 'door_hinge'
    events: list[tuple[float, str]] = field(default_factory=list)   # /sim/events
    base: dict[str, Series] = field(default_factory=dict)  # ground truth base_x/_y (m), _yaw
    recovered: bool = False      # footer-less: read through recover()

    def event_count(self, kind: str) -> int:
        return sum(1 for _, e in self.events if e.split(':', 1)[0].strip() == kind)


def _open_readable(path: Path) -> tuple[Path, bool, tempfile.TemporaryDirectory | None]:
    """(a file mcap's reader opens, whether it had to be recovered, its temporary dir)."""
    if is_complete(path):
        return path, False, None
    tmp = tempfile.TemporaryDirectory(prefix='door_trials-')
    fixed = Path(tmp.name) / path.name
    recover(path, fixed)
    return fixed, True, tmp


def load_trial(path: Path | str) -> Trial:
    """Read the topics the metrics need; a footer-less bag is recovered first."""
    path = Path(path)
    readable, recovered, tmp = _open_readable(path)
    try:
        metadata = read_metadata(readable)
        # the recorder's own 'recording' record is written at its clean stop too (and is all
        # that marks one in bags from before the writer marked its close)
        complete = not recovered and (closed_cleanly(readable) or 'recording' in metadata)
        door_true, door_est = Series(), Series()
        gt: dict[str, Series] = {}
        js: dict[str, Series] = {}
        phases: list[tuple[float, str]] = []
        events: list[tuple[float, str]] = []
        door_joint = 'door_hinge'
        start_ns = int(metadata.get('trial', {}).get('start_time_ns', 0) or 0)
        first_ns = last_ns = None
        with open(readable, 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, message, msg in reader.iter_decoded_messages(
                    topics=list(ANGLE_TOPICS)):
                t_ns = message.log_time
                first_ns = t_ns if first_ns is None else min(first_ns, t_ns)
                last_ns = t_ns if last_ns is None else max(last_ns, t_ns)
                t_s = (t_ns - (start_ns or first_ns)) * 1e-9
                topic = channel.topic
                if topic == '/door_opening/door_angle':
                    door_est.add(t_s, float(msg.data))
                elif topic == '/door_opening/phase':
                    phases.append((t_s, msg.data))
                elif topic == '/sim/events':
                    events.append((t_s, msg.data))
                else:
                    target = gt if topic == '/sim/ground_truth' else js
                    for name, pos in zip(msg.name, msg.position):
                        if name in DOOR_JOINTS:
                            door_joint = name
                            door_true.add(t_s, float(pos))
                        else:
                            target.setdefault(name, Series()).add(t_s, float(pos))
            # the topics above may be missing: the whole bag's span still gives the duration
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None and \
                    summary.statistics.message_count:
                first_ns = summary.statistics.message_start_time
                last_ns = summary.statistics.message_end_time
        duration_s = ((last_ns - first_ns) * 1e-9) if first_ns is not None else 0.0
        arm_gt = {k: v for k, v in gt.items() if k in ARM_JOINTS}
        joints, source = (arm_gt, '/sim/ground_truth') if arm_gt else (
            {k: v for k, v in js.items() if k in ARM_JOINTS}, '/joint_states')
        base = {k: v for k, v in gt.items() if k in BASE_JOINTS}
        return Trial(path, metadata, complete, duration_s, door_true, door_est, joints, source,
                     phases, door_joint, events, base, recovered)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _float(value: str | None) -> float | None:
    try:
        out = float(value) if value not in (None, '') else None
    except ValueError:
        return None
    return out if out is not None and math.isfinite(out) else None


def _max(values: Iterable[float]) -> float | None:
    values = [v for v in values if math.isfinite(v)]
    return max(values) if values else None


def outcome_of(trial: Trial) -> str:
    outcome = trial.metadata.get('outcome', {}).get('outcome')
    if outcome:
        return outcome
    last = trial.phases[-1][1] if trial.phases else ''
    if last == 'aborted':
        return 'aborted'
    if not trial.complete:
        return 'incomplete'
    return 'unknown'


def time_to_success_s(trial: Trial, threshold: float | None) -> float | None:
    """From the behavior's result if it says; else when the door first reaches `threshold`."""
    reported = _float(trial.metadata.get('outcome', {}).get('time_to_success_s'))
    if reported is not None:
        return reported
    if threshold is None:
        outcome = trial.metadata.get('outcome', {})
        threshold = _float(outcome.get('success_target_rad', outcome.get('success_target_m')))
    if threshold is None:
        return None
    series = trial.door_true if trial.door_true.value else trial.door_estimate
    start = next((t for t, p in trial.phases if p == 'drive_away'), 0.0)
    for t, v in zip(series.t_s, series.value):
        if math.isfinite(v) and v >= threshold:
            return max(0.0, t - start)
    return None


def _value_at(series: Series, t_s: float) -> float | None:
    """The last sample at or before t_s (the first one if t_s precedes them all)."""
    if not series.t_s:
        return None
    i = max(0, bisect.bisect_right(series.t_s, t_s) - 1)
    return series.value[i]


def drive_window(trial: Trial) -> tuple[float, float] | None:
    """From the start of drive_away to the next phase (release, or an abort): while the base
    pulls the door. After it the released door swings on by its own momentum."""
    for i, (t, phase) in enumerate(trial.phases):
        if phase == 'drive_away':
            end = trial.phases[i + 1][0] if i + 1 < len(trial.phases) else math.inf
            return t, end
    return None


def drive_peak(trial: Trial) -> tuple[float, float] | None:
    """(time, value) of the largest ground-truth opening within the drive window."""
    window = drive_window(trial)
    door = trial.door_true
    if window is None:
        return None
    inside = [(t, v) for t, v in zip(door.t_s, door.value)
              if window[0] <= t <= window[1] and math.isfinite(v)]
    return max(inside, key=lambda tv: tv[1]) if inside else None


def drive_travel_m(trial: Trial) -> float | None:
    """Ground-truth distance the base covered from the start of drive_away to the largest
    opening of the drive: the drive length at which the straight-line model is compared."""
    window, peak = drive_window(trial), drive_peak(trial)
    bx, by = trial.base.get('base_x'), trial.base.get('base_y')
    if window is None or peak is None or bx is None or by is None:
        return None
    x0, y0, x1, y1 = (_value_at(bx, window[0]), _value_at(by, window[0]),
                      _value_at(bx, peak[0]), _value_at(by, peak[0]))
    if None in (x0, y0, x1, y1):
        return None
    return math.hypot(x1 - x0, y1 - y0)


def drive_start_base(trial: Trial) -> tuple[float, float, float] | None:
    """Ground-truth base_link (x, y, yaw) in the door frame as drive_away began: the grasp the
    base really took."""
    window = drive_window(trial)
    series = [trial.base.get(k) for k in ('base_x', 'base_y', 'base_yaw')]
    if window is None or any(s is None for s in series):
        return None
    values = [_value_at(s, window[0]) for s in series]
    return None if None in values else (values[0], values[1], values[2])


def metrics(trial: Trial, threshold: float | None = None) -> dict[str, object]:
    """One table row. Door angles in degrees; a drawer's opening stays in metres (_m)."""
    is_drawer = trial.door_joint == 'drawer_slide'
    true_max = _max(trial.door_true.value)
    est_max = _max(trial.door_estimate.value)
    best = true_max if true_max is not None else est_max
    conv = (lambda v: v) if is_drawer else math.degrees
    unit = 'm' if is_drawer else 'deg'
    tts = time_to_success_s(trial, threshold)
    result = trial.metadata.get('outcome', {})
    row: dict[str, object] = {
        'bag': trial.path.name,
        'object': result.get('object', ''),
        'theta3_0_deg': _fmt(_deg1(result.get('theta3_0_rad')), 1),
        'gamma_deg': _fmt(_deg1(result.get('gamma_rad')), 1),
        'outcome': outcome_of(trial),
        f'max_opening_{unit}': _fmt(conv(best) if best is not None else None),
        f'max_opening_est_{unit}': _fmt(conv(est_max) if est_max is not None else None),
        'time_to_success_s': _fmt(tts),
        'duration_s': _fmt(trial.duration_s),
        'last_phase': trial.phases[-1][1] if trial.phases else '',
        'collisions': trial.event_count('collision'),
        'breakaways': trial.event_count('breakaway'),
        'complete': 'yes' if trial.complete else 'recovered' if trial.recovered else 'cut short',
    }
    predicted = _float(result.get(f'predicted_max_opening_{"m" if is_drawer else "rad"}'))
    row[f'predicted_max_opening_{unit}'] = _fmt(conv(predicted) if predicted is not None
                                                else None)
    return row


def _deg1(value: str | None) -> float | None:
    rad = _float(value)
    return None if rad is None else math.degrees(rad)


def _fmt(value: float | None, digits: int = 2) -> str:
    return '' if value is None else f'{value:.{digits}f}'


def _columns(rows: Sequence[dict[str, object]]) -> list[str]:
    """Every row's keys, in the order of the fullest row: a sweep that begins with poses not
    run (a few keys) keeps the measured trials' column order."""
    cols: list[str] = []
    for row in sorted(rows, key=len, reverse=True):
        cols += [k for k in row if k not in cols]
    return cols


def markdown_table(rows: Sequence[dict[str, object]]) -> str:
    cols = _columns(rows)
    lines = ['| ' + ' | '.join(cols) + ' |', '|' + '|'.join('---' for _ in cols) + '|']
    lines += ['| ' + ' | '.join(str(r.get(c, '')) for c in cols) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def csv_text(rows: Sequence[dict[str, object]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows), lineterminator='\n')
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _deg(values: Sequence[float]) -> list[float]:
    return [math.degrees(v) for v in values]


def plot_trial(trial: Trial, out_png: Path) -> Path:
    """The paper's Fig. 6 form: door angle and the free joints' angles over time, degrees."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_door, ax_joints) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    is_drawer = trial.door_joint == 'drawer_slide'
    conv = (lambda v: list(v)) if is_drawer else _deg
    if trial.door_true.value:
        ax_door.plot(trial.door_true.t_s, conv(trial.door_true.value), label='ground truth')
    if trial.door_estimate.value:
        ax_door.plot(trial.door_estimate.t_s, conv(trial.door_estimate.value), '--',
                     label='estimate (odometry + kinematics)')
    ax_door.set_ylabel('drawer opening [m]' if is_drawer else 'door angle θ1 [deg]')
    labels = {'base_yaw_joint': 'θ4 (base_yaw_joint)', 'wrist_yaw_joint': 'θ3 (wrist_yaw_joint)'}
    for name, series in sorted(trial.joints.items()):
        ax_joints.plot(series.t_s, _deg(series.value), label=labels.get(name, name))
    ax_joints.set_ylabel(f'joint angle [deg] ({trial.joint_source})')
    ax_joints.set_xlabel('time since trial start [s]')
    for t, phase in trial.phases:
        for ax in (ax_door, ax_joints):
            ax.axvline(t, color='0.85', linewidth=0.8, zorder=0)
        ax_door.annotate(phase, (t, 1.0), xycoords=('data', 'axes fraction'), fontsize=6,
                         rotation=90, va='top', ha='right', color='0.4')
    for ax in (ax_door, ax_joints):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc='best', fontsize=8)
    fig.suptitle(f'{trial.path.name}: {outcome_of(trial)}')
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def plot_overlay(trials: Sequence[Trial], out_png: Path) -> Path:
    """Door angle of several trials on one axis, to compare them."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for trial in trials:
        series = trial.door_true if trial.door_true.value else trial.door_estimate
        ax.plot(series.t_s, _deg(series.value), label=trial.path.stem)
    ax.set_xlabel('time since trial start [s]')
    ax.set_ylabel('door angle θ1 [deg]')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


@dataclass(frozen=True)
class Report:
    rows: list[dict[str, object]]
    markdown: str
    csv_path: Path
    markdown_path: Path
    plots: list[Path]
    replays: list[Path] = field(default_factory=list)


def analyze(bags: Sequence[Path | str], out_dir: Path | str, *,
            threshold_rad: float | None = None, plots: bool = True, replay: bool = False,
            progress: Callable[[Path], None] | None = None) -> Report:
    """The table, and per bag (plots): the angle plot, the top-down replay GIF and the key
    moments (replay_picture.py); `replay`: the bag's replay copy with /tf (replay.py).
    `progress(bag)` is called after each bag."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trials, pngs, replays = [], [], []
    for bag in bags:
        trial = load_trial(bag)
        trials.append(trial)
        if plots:
            from atrv_trials.replay_picture import replay_pictures, trial_view

            pngs.append(plot_trial(trial, out_dir / f'{trial.path.stem}_angles.png'))
            pictures = replay_pictures(trial_view(bag, trial), out_dir)
            pngs += [pictures.gif, pictures.key_moments]
        if replay:
            from atrv_trials.replay import write_replay

            replays.append(write_replay(bag, out_dir / f'{trial.path.stem}_replay.mcap').path)
        if progress is not None:
            progress(Path(bag))
    rows = [metrics(t, threshold_rad) for t in trials]
    table = markdown_table(rows)
    md_path, csv_path = out_dir / 'trials.md', out_dir / 'trials.csv'
    md_path.write_text(table)
    csv_path.write_text(csv_text(rows))
    if plots and len(trials) > 1:
        pngs.append(plot_overlay(trials, out_dir / 'door_angle_all.png'))
    return Report(rows, table, csv_path, md_path, pngs, replays)


# ---- the paper's Table 2 form -----------------------------------------------------------------
PoseKey = tuple[int, int]   # (theta3(0), gamma) rounded to whole degrees


@dataclass(frozen=True)
class ModelReference:
    """What the kinematic model says, set beside the simulated trials of a sweep.

    `success_opening` is the object's own success opening (eq. 9, a fixed angle or a drawer's
    travel fraction; rad or m), which a sweep may put out of the behaviour's reach to measure
    the largest opening; `straight` / `corrected` are the model's success per start pose;
    `opening_after(theta3_0, gamma, travel_m)` is the model's opening after a straight drive
    of that length (None once the chain has failed).
    """

    success_opening: float
    straight: dict[PoseKey, bool]
    corrected: dict[PoseKey, bool]
    opening_after: Callable[[float, float, float], float | None] | None = None
    # (theta3_0, gamma, base_link (x, y, yaw) in the door frame at the start of the drive,
    # travel_m) -> (travel left to the straight drive's end from that real grasp in m, the
    # same as the opening it leaves, measured on the planned pose's approach to its limit)
    short_of_real_limit: Callable[[float, float, tuple[float, float, float], float],
                                  tuple[float, float] | None] | None = None
    # the course-corrected drive under the guards door_opener drives it with (braking room,
    # reach margin, wall and leaf clearance), per pose the base can reach; empty: not computed
    guarded: dict[PoseKey, bool] = field(default_factory=dict)


@dataclass(frozen=True)
class NotRun:
    """A sweep pose the behaviour refused to start (e.g. the robot cannot reach its grasp)."""

    theta3_0_rad: float
    gamma_rad: float
    reason: str
    course_corrected: bool = False


def pose_key(theta3_0_rad: float, gamma_rad: float) -> PoseKey:
    return round(math.degrees(theta3_0_rad)), round(math.degrees(gamma_rad))


def _yes_no(value: bool | None) -> str:
    return '' if value is None else ('yes' if value else 'no')


def trial_pose(trial: Trial, *, as_driven: bool = False) -> tuple[float, float] | None:
    """(theta3_0, gamma) in rad from the trial's result metadata, if it has them: the pose
    asked for (a sweep's), or with `as_driven` the one door_opener planned and drove from.
    They differ where it moved a stretched arm's theta3(0) (`asked_theta3_0_rad`)."""
    outcome = trial.metadata.get('outcome', {})
    t3, g = _float(outcome.get('theta3_0_rad')), _float(outcome.get('gamma_rad'))
    asked = None if as_driven else _float(outcome.get('asked_theta3_0_rad'))
    t3 = t3 if asked is None else asked
    return None if t3 is None or g is None else (t3, g)


def trial_course_correction(trial: Trial) -> bool | None:
    """Whether the trial ran with course correction (the result's drive strategy, else
    door_opener's recorded parameter, as bags before the strategy was in the result have it);
    None when the bag does not say."""
    strategy = trial.metadata.get('outcome', {}).get('drive_strategy')
    if strategy:
        return strategy == 'course_correction'
    value = trial.metadata.get('parameters:/door_opener', {}).get('course_correction')
    return None if value in (None, '', 'auto') else str(value).lower() == 'true'


_PEAK_FORCE = re.compile(r'^(?:grasp:\s*released \(peak|breakaway:)\s*([0-9.]+) N')


def grasp_peak_force_n(trial: Trial) -> float | None:
    """The largest magnet force (N) the simulator reported for the trial's grasps: the peak
    of each grasp on its release (`grasp: released (peak X N ...)`) and the force a breakaway
    tore it off at (`breakaway: X N ...`); None when the bag has neither."""
    forces = [float(m.group(1)) for _, e in trial.events if (m := _PEAK_FORCE.match(e))]
    return max(forces) if forces else None


def sweep_rows(entries: Sequence[Trial | NotRun],
               model: ModelReference | None = None) -> list[dict[str, object]]:
    """One row per pose: the model's largest opening for the straight drive (predicted) and
    its opening after the drive length the base really covered (at_travel) against the
    simulated largest opening; deviation = simulated - at_travel, the model's error, while
    short_of_limit = predicted - at_travel is how early the behaviour stopped (its braking
    margin). Collisions (C) and breakaways (B) are marked; a pose that was not run says why."""
    rows = []
    for entry in entries:
        if isinstance(entry, NotRun):
            is_drawer, unit = False, 'deg'
            pose: tuple[float, float] | None = (entry.theta3_0_rad, entry.gamma_rad)
            row: dict[str, object] = {
                'theta3_0_deg': _fmt(math.degrees(entry.theta3_0_rad), 1),
                'gamma_deg': _fmt(math.degrees(entry.gamma_rad), 1),
                'course_corrected': str(entry.course_corrected).lower(),
                'outcome': 'not run', 'note': entry.reason}
        else:
            m = metrics(entry)
            is_drawer = entry.door_joint == 'drawer_slide'
            unit = 'm' if is_drawer else 'deg'
            pose, driven = trial_pose(entry), trial_pose(entry, as_driven=True)
            predicted = _float(str(m.get(f'predicted_max_opening_{unit}', '')))
            peak, window = drive_peak(entry), drive_window(entry)
            simulated = None if peak is None else (peak[1] if is_drawer
                                                   else math.degrees(peak[1]))
            drove = window is not None
            travel = drive_travel_m(entry) if drove else None
            at_travel = None
            if model is not None and model.opening_after is not None and driven is not None \
                    and travel is not None:
                value = model.opening_after(driven[0], driven[1], travel)
                at_travel = None if value is None else (value if is_drawer
                                                        else math.degrees(value))
            deviation = None if at_travel is None or simulated is None else simulated - at_travel
            short = None if at_travel is None or predicted is None else predicted - at_travel
            real_short = None
            start = drive_start_base(entry)
            if model is not None and model.short_of_real_limit is not None and \
                    driven is not None and travel is not None and start is not None:
                real_short = model.short_of_real_limit(driven[0], driven[1], start, travel)
            outcome = entry.metadata.get('outcome', {})
            course = trial_course_correction(entry)
            during = [e for t, e in entry.events if window is not None
                      and window[0] <= t <= window[1]]
            kinds = {e.split(':', 1)[0].strip() for e in during}
            moved = pose is not None and driven is not None and pose[0] != driven[0]
            note = '' if drove and m['outcome'] != 'aborted' else str(
                outcome.get('reason', '') or outcome.get('message', ''))
            if moved:
                note = '; '.join(n for n in (f'driven from theta3_0 '
                                             f'{math.degrees(driven[0]):.1f} deg (off a '
                                             'stretched arm)', note) if n)
            row = {
                'theta3_0_deg': (m['theta3_0_deg'] if pose is None
                                 else _fmt(math.degrees(pose[0]), 1)),
                'gamma_deg': m['gamma_deg'],
                'course_corrected': '' if course is None else str(course).lower(),
                f'predicted_{unit}': _fmt(predicted), 'travel_m': _fmt(travel, 3),
                f'at_travel_{unit}': _fmt(at_travel), f'simulated_{unit}': _fmt(simulated),
                f'deviation_{unit}': _fmt(deviation), f'short_of_limit_{unit}': _fmt(short),
                'short_of_real_limit_m': _fmt(None if real_short is None else real_short[0], 4),
                f'short_of_real_limit_{unit}': _fmt(
                    None if real_short is None else (real_short[1] if is_drawer
                                                     else math.degrees(real_short[1]))),
                'events': ''.join(('C' * ('collision' in kinds), 'B' * ('breakaway' in kinds))),
                'peak_force_n': _fmt(grasp_peak_force_n(entry), 1),
                'outcome': m['outcome'], 'note': note,
            }
        if model is not None:
            target = model.success_opening if is_drawer else math.degrees(model.success_opening)
            simulated = _float(str(row.get(f'simulated_{unit}', '')))
            key = pose_key(*pose) if pose is not None else None
            row['reached_success'] = _yes_no(None if simulated is None else simulated >= target)
            row['model_straight'] = _yes_no(model.straight.get(key))
            row['model_corrected'] = _yes_no(model.corrected.get(key))
            if model.guarded:
                row['model_guarded'] = _yes_no(model.guarded.get(key))
        row['bag'] = '' if isinstance(entry, NotRun) else entry.path.name
        rows.append(row)
    return rows


_SWEEP_LEGEND = (
    "- predicted: the kinematic model's largest opening for the straight drive",
    '- simulated: the ground-truth largest opening while driving (drive_away; the released '
    'door swings on afterwards)',
    '- travel_m: the ground-truth distance the base drove up to that largest opening',
    "- at_travel: the model's opening after that distance (from the theta3_0 door_opener "
    'drove from: it plans a stretched arm, theta3_0 0, a few degrees bent, and the note says '
    'so; predicted is that pose\'s too)',
    "- deviation = simulated - at_travel: the model's error",
    '- short_of_limit = predicted - at_travel: how far short of the kinematic limit the '
    'behaviour stopped (it brakes to stay inside the arm workspace)',
    "- short_of_real_limit: the same from the grasp the base really took (the approach stops "
    "within millimetres of the planned pose and the arm re-aims, which moves the limit by up "
    "to centimetres): the travel left to that limit (m) and the opening it leaves on the "
    "model's approach to its limit",
    '- events while driving: C = contact of the robot with the door or the wall, B = grasp '
    'breakaway',
    "- peak_force_n: the simulator's largest magnet force over the trial's grasps (its peak on "
    'release, or the force a breakaway tore it off at)',
    '- not run: door_opener refused the pose; the note says why',
    "- model_straight, model_corrected, model_guarded: whether the kinematic model reaches the "
    'success opening driving straight; course-corrected by a base that follows any path (its '
    'arm mount on the turning point, no margins); and course-corrected as door_opener drives it '
    '(the mount off the turning point, braking room, reach margin, wall and leaf clearance; '
    'only where the base can reach the grasp)',
)


def _spread(values: Sequence[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    return max(abs(v) for v in values), math.sqrt(sum((v - mean) ** 2 for v in values)
                                                   / len(values))


def sweep_markdown(object_name: str, entries: Sequence[Trial | NotRun], *,
                   command: str | None = None, model: ModelReference | None = None) -> str:
    rows = sweep_rows(entries, model)
    trials = [e for e in entries if isinstance(e, Trial)]
    unit = 'm' if trials and trials[0].door_joint == 'drawer_slide' else 'deg'
    command = command or f'door_trials sweep --door {object_name}'
    lines = [f'# Sweep: {object_name}', '',
             f'Generated by `{command}`.', '',
             *_SWEEP_LEGEND, '',
             markdown_table(rows)]

    def values(column: str, events: str | None) -> list[float]:
        """The column's numbers over the rows whose events are exactly `events` (None: all
        rows without a breakaway, whose door ran free of the hand before the drive ended)."""
        return [v for r in rows if (v := _float(str(r.get(column, '')))) is not None
                and (str(r.get('events', '')) == events if events is not None
                     else 'B' not in str(r.get('events', '')))]

    for label, events in (('without contact', ''), ('with contact (C)', 'C')):
        devs = values(f'deviation_{unit}', events)
        if devs:
            worst, std = _spread(devs)
            lines.append(f'- deviation, {len(devs)} driven trials {label}: max |deviation| '
                         f'{worst:.2f} {unit}, std {std:.2f} {unit}')
    broke = [r for r in rows if 'B' in str(r.get('events', ''))]
    if broke:
        lines.append(f'- {len(broke)} trial(s) with a breakaway (B) left out of the deviation: '
                     'the door ran free of the hand before the drive ended')
    shorts = values(f'short_of_limit_{unit}', None)
    if shorts:
        lines.append(f'- short of the kinematic limit: {min(shorts):.2f} to {max(shorts):.2f} '
                     f'{unit} (the behaviour brakes to stop inside the arm workspace)')
    real = values(f'short_of_real_limit_{unit}', None)
    real_m = values('short_of_real_limit_m', None)
    if real:
        lines.append(f'- short of the kinematic limit from the grasp the base took: '
                     f'{min(real):.2f} to {max(real):.2f} {unit} ({min(real_m) * 1000:.1f} to '
                     f'{max(real_m) * 1000:.1f} mm of travel)')
    forces = values('peak_force_n', None)
    torn = [f for r in rows if 'B' in str(r.get('events', ''))
            and (f := _float(str(r.get('peak_force_n', '')))) is not None]
    if forces or torn:
        lines.append(f'- peak magnet force: {min(forces + torn):.1f} to {max(forces + torn):.1f} N'
                     + (f', {min(forces):.1f} to {max(forces):.1f} N without a breakaway'
                        if torn and forces else ''))
    not_run = [r for r in rows if r['outcome'] == 'not run']
    if not_run:
        lines.append(f'- not run: {len(not_run)} of {len(rows)} poses (the base cannot reach '
                     f'their grasp)')
    if model is not None:
        target = (f'{model.success_opening:.3f} m' if unit == 'm'
                  else f'{math.degrees(model.success_opening):.1f} deg')
        reached = sum(1 for r in rows if r['reached_success'] == 'yes')
        lines.append(f'- reached the success opening ({target}): simulated {reached} of '
                     f'{len(rows)}; kinematic model: straight {sum(model.straight.values())} of '
                     f'{len(model.straight)}, course-corrected {sum(model.corrected.values())} '
                     f'of {len(model.corrected)}'
                     + (f', course-corrected under its guards {sum(model.guarded.values())} of '
                        f'the {len(model.guarded)} the base can reach' if model.guarded else ''))
    by_mode: dict[str, list[dict[str, object]]] = {}
    for r in rows:
        if r['outcome'] == 'not run':
            continue
        by_mode.setdefault('course-corrected' if str(r['course_corrected']).lower() == 'true'
                           else 'straight', []).append(r)
    for mode, group in by_mode.items():
        ok = sum(1 for r in group if r['outcome'] == 'success')
        lines.append(f'- behaviour outcome, {mode}: {ok} of {len(group)} trials run succeeded')
    return '\n'.join(lines) + '\n'
