"""Trial bags -> metrics, tables and plots (ROS-free; reads with mcap + mcap-ros2-support).

Per trial: outcome, maximum opening, time to success, duration. The door angle comes from the
simulator's ground truth (`door_hinge` on /sim/ground_truth) when present, else from the
behavior's estimate (/door_opening/door_angle); both are kept. Joint angles come from ground
truth when present (the driver reports NaN while a clutch is open), else /joint_states.
Angles are radians inside; degrees only in the table columns named *_deg and on plot axes.
"""

from __future__ import annotations

import csv
import io
import math
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from door_opening_behavior.mcap_writer import is_complete, read_metadata, recover

DOOR_JOINTS = ('door_hinge', 'drawer_slide')
ARM_JOINTS = ('base_yaw_joint', 'wrist_yaw_joint')  # theta4, theta3 in the paper
ANGLE_TOPICS = ('/door_opening/door_angle', '/sim/ground_truth', '/joint_states',
                '/door_opening/phase', '/sim/events')


@dataclass
class Series:
    t_s: list[float] = field(default_factory=list)
    value: list[float] = field(default_factory=list)

    def add(self, t_s: float, value: float) -> None:
        self.t_s.append(t_s)
        self.value.append(value)

    def finite(self) -> list[float]:
        return [v for v in self.value if math.isfinite(v)]


@dataclass
class Trial:
    path: Path
    metadata: dict[str, dict[str, str]]
    complete: bool
    duration_s: float
    door_true: Series            # door_hinge (rad) or drawer_slide (m), from ground truth
    door_estimate: Series        # /door_opening/door_angle
    joints: dict[str, Series]    # name -> rad, ground truth preferred
    joint_source: str
    phases: list[tuple[float, str]]
    door_joint: str = 'door_hinge'
    events: list[tuple[float, str]] = field(default_factory=list)   # /sim/events

    def event_count(self, kind: str) -> int:
        return sum(1 for _, e in self.events if e.split(':', 1)[0].strip() == kind)


def _open_readable(path: Path) -> tuple[Path, bool, tempfile.TemporaryDirectory | None]:
    if is_complete(path):
        return path, True, None
    tmp = tempfile.TemporaryDirectory(prefix='door_trials-')
    fixed = Path(tmp.name) / path.name
    recover(path, fixed)
    return fixed, False, tmp


def load_trial(path: Path | str) -> Trial:
    """Read the topics the metrics need; a crashed (footer-less) bag is recovered first."""
    path = Path(path)
    readable, complete, tmp = _open_readable(path)
    try:
        metadata = read_metadata(readable)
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
        return Trial(path, metadata, complete, duration_s, door_true, door_est, joints, source,
                     phases, door_joint, events)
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
        'complete': 'yes' if trial.complete else 'recovered',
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
    cols: list[str] = []
    for row in rows:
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


def analyze(bags: Sequence[Path | str], out_dir: Path | str, *,
            threshold_rad: float | None = None, plots: bool = True) -> Report:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trials = [load_trial(b) for b in bags]
    rows = [metrics(t, threshold_rad) for t in trials]
    table = markdown_table(rows)
    md_path, csv_path = out_dir / 'trials.md', out_dir / 'trials.csv'
    md_path.write_text(table)
    csv_path.write_text(csv_text(rows))
    pngs: list[Path] = []
    if plots:
        pngs = [plot_trial(t, out_dir / f'{t.path.stem}_angles.png') for t in trials]
        if len(trials) > 1:
            pngs.append(plot_overlay(trials, out_dir / 'door_angle_all.png'))
    return Report(rows, table, csv_path, md_path, pngs)


# ---- the paper's Table 2 form -----------------------------------------------------------------
PoseKey = tuple[int, int]   # (theta3(0), gamma) rounded to whole degrees


@dataclass(frozen=True)
class ModelVerdicts:
    """What the kinematic model says of each start pose, set beside the simulated trials.

    `success_opening` is the object's own success opening (eq. 9, a fixed angle or a drawer's
    travel fraction; rad or m), which a sweep may have put out of the behaviour's reach to
    measure the maximum opening; `straight` and `corrected` are the model's success per pose.
    """

    success_opening: float
    straight: dict[PoseKey, bool]
    corrected: dict[PoseKey, bool]


def pose_key(theta3_0_rad: float, gamma_rad: float) -> PoseKey:
    return round(math.degrees(theta3_0_rad)), round(math.degrees(gamma_rad))


def _yes_no(value: bool | None) -> str:
    return '' if value is None else ('yes' if value else 'no')


def sweep_rows(trials: Sequence[Trial],
               model: ModelVerdicts | None = None) -> list[dict[str, object]]:
    """Predicted vs simulated maximum opening per (theta3(0), gamma), with events marked; with
    `model`, whether the simulated door reached the success opening and the model's verdicts."""
    rows = []
    for trial in trials:
        m = metrics(trial)
        is_drawer = trial.door_joint == 'drawer_slide'
        unit = 'm' if is_drawer else 'deg'
        predicted = _float(str(m.get(f'predicted_max_opening_{unit}', '')))
        simulated = _float(str(m.get(f'max_opening_{unit}', '')))
        deviation = None if predicted is None or simulated is None else simulated - predicted
        marks = ''.join(('C' * bool(m['collisions']), 'B' * bool(m['breakaways'])))
        row: dict[str, object] = {
            'theta3_0_deg': m['theta3_0_deg'], 'gamma_deg': m['gamma_deg'],
            'course_corrected': trial.metadata.get('outcome', {}).get('course_correction', ''),
            f'predicted_{unit}': _fmt(predicted), f'simulated_{unit}': _fmt(simulated),
            f'deviation_{unit}': _fmt(deviation), 'events': marks, 'outcome': m['outcome'],
        }
        if model is not None:
            target = model.success_opening if is_drawer else math.degrees(model.success_opening)
            key = None
            if m['theta3_0_deg'] != '' and m['gamma_deg'] != '':
                key = round(float(str(m['theta3_0_deg']))), round(float(str(m['gamma_deg'])))
            row['reached_success'] = _yes_no(None if simulated is None else simulated >= target)
            row['model_straight'] = _yes_no(model.straight.get(key))
            row['model_corrected'] = _yes_no(model.corrected.get(key))
        row['bag'] = trial.path.name
        rows.append(row)
    return rows


def sweep_markdown(object_name: str, trials: Sequence[Trial], *, command: str | None = None,
                   model: ModelVerdicts | None = None) -> str:
    rows = sweep_rows(trials, model)
    is_drawer = bool(trials) and trials[0].door_joint == 'drawer_slide'
    unit = 'm' if is_drawer else 'deg'
    devs = [d for r in rows if (d := _float(str(r[f'deviation_{unit}']))) is not None]
    command = command or f'door_trials sweep --door {object_name}'
    lines = [f'# Sweep: {object_name}', '',
             f'Generated by `{command}`.', '',
             'predicted: the kinematic model\'s maximum opening for a straight drive; '
             'simulated: the ground-truth maximum in the full simulated stack; events: '
             'C = robot-door collision, B = grasp breakaway.', '',
             markdown_table(rows)]
    if devs:
        mean = sum(devs) / len(devs)
        std = math.sqrt(sum((d - mean) ** 2 for d in devs) / len(devs))
        lines.append(f'- max |deviation|: {max(abs(d) for d in devs):.2f} {unit}; '
                     f'std deviation: {std:.2f} {unit} over {len(devs)} trials')
    if model is not None:
        target = (f'{model.success_opening:.3f} m' if is_drawer
                  else f'{math.degrees(model.success_opening):.1f} deg')
        reached = sum(1 for r in rows if r['reached_success'] == 'yes')
        straight = sum(model.straight.values())
        corrected = sum(model.corrected.values())
        lines.append(f'- reached the success opening ({target}): simulated {reached} of '
                     f'{len(rows)}; kinematic model: straight {straight} of '
                     f'{len(model.straight)}, course-corrected {corrected} of '
                     f'{len(model.corrected)}')
    by_mode: dict[str, list[dict[str, object]]] = {}
    for r in rows:
        by_mode.setdefault('course-corrected' if str(r['course_corrected']).lower() == 'true'
                           else 'straight', []).append(r)
    for mode, group in by_mode.items():
        ok = sum(1 for r in group if r['outcome'] == 'success')
        lines.append(f'- behaviour outcome, {mode}: {ok} of {len(group)} trials succeeded')
    return '\n'.join(lines) + '\n'
