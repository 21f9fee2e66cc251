"""Top-down replay pictures of trials (ROS-free; matplotlib, Agg).

Per trial, in the odom frame: an animated GIF (matplotlib's Pillow writer, no ffmpeg) of the
base footprint, the arm's links, the wall, the door leaf at the estimated and at the true
opening, the planned path and the base's track, with the phase and the time on every frame and
the door angle over time beside it; and a still of the key moments (grasp, release, peak
opening). Per sweep, one sheet of small multiples: each start pose's track and final door,
framed by its outcome.

The geometry is the trial's own: the base box and the arm from the bag's URDF
(/robot_description), the door frame from door_opener's recorded scene (its hinge marker),
the leaf's size from the object's profile. A bag without a scene places the door from its
result (theta3(0), gamma) and the base pose when the grasp began. The true opening is the
simulator's ground truth, so a robot's bag shows the estimate only.
"""

from __future__ import annotations

import bisect
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

from atrv_common.config_files import config_file  # noqa: E402
from atrv_common.profiles import ObjectProfile, load_objects  # noqa: E402
from atrv_description.chain import link_positions, urdf_joints  # noqa: E402
from atrv_trials import analysis  # noqa: E402
from atrv_trials.replay import BagMotion, RecordedMarker, read_motion  # noqa: E402
from door_opening_behavior import scene  # noqa: E402
from door_opening_behavior.approach import Pose2D  # noqa: E402

# Modest on purpose: a few seconds per trial on two cores.
MAX_FRAMES = 80
MIN_FRAME_STEP_S = 0.1
GIF_FPS = 10
GIF_DPI = 72
FIGSIZE_IN = (9.0, 4.2)
ARM_LINKS = ('arm_mount_link', 'wrist_link', 'magnet_link')
MARKER_CUBE, MARKER_LINE_STRIP = 1, 4
OUTCOME_COLOURS = {'success': 'tab:green', 'unconfirmed': 'tab:olive', 'failure': 'tab:red',
                   'aborted': 'tab:red', 'not run': '0.6'}


def _at(times: Sequence[float], values: Sequence, t_s: float):
    """The last value at or before t_s (the first one before them all); None if none."""
    if not times:
        return None
    return values[max(0, bisect.bisect_right(times, t_s) - 1)]


def _box_size(urdf: str, link: str) -> tuple[float, float] | None:
    for element in ET.fromstring(urdf).iter('link'):
        if element.get('name') == link:
            box = element.find('visual/geometry/box')
            if box is not None:
                x, y, _z = (float(v) for v in box.get('size').split())
                return x, y
    return None


def trial_profile(trial: analysis.Trial) -> ObjectProfile | None:
    """The object the trial opened, from its result or door_opener's recorded parameters."""
    name = trial.metadata.get('outcome', {}).get('object') or trial.metadata.get(
        'parameters:/door_opener', {}).get('object_profile', '').strip("'")
    if not name:
        return None
    return load_objects(config_file('doors.yaml')).get(name)


@dataclass
class TrialView:
    """One trial as the pictures need it, every series on the trial's time axis (s)."""

    trial: analysis.Trial
    motion: BagMotion
    profile: ObjectProfile | None
    door_in_odom: Pose2D | None
    footprint_m: tuple[float, float]
    joints: list

    def __post_init__(self) -> None:
        t0 = self.motion.start_ns
        self.base_t = [(t - t0) * 1e-9 for t, *_ in self.motion.odom]
        self.base = [Pose2D(x, y, yaw) for _, x, y, yaw in self.motion.odom]
        self.joint_t = [(t - t0) * 1e-9 for t, _ in self.motion.joints]
        self.joint_values = [v for _, v in self.motion.joints]
        self.scene_t = [(t - t0) * 1e-9 for t, _ in self.motion.scene]
        self.scenes = [m for _, m in self.motion.scene]
        self.phase_t = [t for t, _ in self.trial.phases]
        self.phase_names = [p for _, p in self.trial.phases]

    @property
    def is_drawer(self) -> bool:
        return self.trial.door_joint == 'drawer_slide'

    def span_s(self) -> tuple[float, float]:
        times = self.base_t + self.trial.door_estimate.t_s + self.trial.door_true.t_s
        return (min(times), max(times)) if times else (0.0, 0.0)

    def phase(self, t_s: float) -> str:
        return _at(self.phase_t, self.phase_names, t_s) or ''

    def base_pose(self, t_s: float) -> Pose2D | None:
        return _at(self.base_t, self.base, t_s)

    def estimate(self, t_s: float) -> float | None:
        s = self.trial.door_estimate
        return _at(s.t_s, s.value, t_s) if s.t_s and t_s >= s.t_s[0] else None

    def truth(self, t_s: float) -> float | None:
        s = self.trial.door_true
        return _at(s.t_s, s.value, t_s)

    def scene_at(self, t_s: float) -> list[RecordedMarker]:
        return _at(self.scene_t, self.scenes, t_s) or (self.scenes[0] if self.scenes else [])

    def arm_xy(self, t_s: float) -> list[tuple[float, float]]:
        base, values = self.base_pose(t_s), _at(self.joint_t, self.joint_values, t_s)
        if base is None or not self.joints:
            return []
        links = link_positions(self.joints, values or {})
        out = []
        for name in ARM_LINKS:
            if name in links:
                p = base.compose(Pose2D(links[name][0], links[name][1], 0.0))
                out.append((p.x_m, p.y_m))
        return out

    def footprint_xy(self, t_s: float) -> list[tuple[float, float]]:
        base = self.base_pose(t_s)
        if base is None:
            return []
        hx, hy = self.footprint_m[0] / 2, self.footprint_m[1] / 2
        corners = ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy), (hx, hy))
        return [(p.x_m, p.y_m) for p in (base.compose(Pose2D(x, y, 0.0)) for x, y in corners)]

    def leaf_xy(self, opening: float | None) -> list[tuple[float, float]]:
        if opening is None or self.profile is None or self.door_in_odom is None:
            return []
        corners = scene.leaf_outline(self.profile, self.door_in_odom, opening)
        return corners + corners[:1]

    def key_times(self) -> list[tuple[str, float]]:
        """(label, time) of the grasp, the release and the peak opening (when the ground
        truth, else the estimate, first came within half a degree or 5 mm of its largest)."""
        out = []
        for label in ('grasp', 'release'):
            t = next((t for t, p in self.trial.phases if p == label), None)
            if t is not None:
                out.append((label, t))
        series = self.trial.door_true if self.trial.door_true.value else \
            self.trial.door_estimate
        finite = [(t, v) for t, v in zip(series.t_s, series.value) if math.isfinite(v)]
        if finite:
            top = max(v for _, v in finite)
            near = 0.005 if self.is_drawer else math.radians(0.5)
            out.append(('peak opening', next(t for t, v in finite if v >= top - near)))
        return sorted(out, key=lambda item: item[1])


def _door_from_result(trial: analysis.Trial, motion: BagMotion,
                      profile: ObjectProfile) -> Pose2D | None:
    """A bag without a scene: the door frame from the start pose in the result and the base's
    odometry when the grasp began (the grasp pose)."""
    from door_opening_behavior.kinematics import load_robot

    pose = analysis.trial_pose(trial)
    t_grasp = next((t for t, p in trial.phases if p == 'grasp'), None)
    if pose is None or t_grasp is None or not motion.odom:
        return None
    t_ns = motion.start_ns + int(t_grasp * 1e9)
    sample = _at([t for t, *_ in motion.odom], motion.odom, t_ns)
    grasp = Pose2D(*sample[1:])
    robot = load_robot(config_file('robot.yaml'))
    return scene.door_in_odom_of(profile, robot, grasp, pose[0], pose[1])


def trial_view(bag: Path | str, trial: analysis.Trial | None = None) -> TrialView:
    trial = trial or analysis.load_trial(bag)
    motion = read_motion(bag)
    profile = trial_profile(trial)
    urdf = motion.urdf
    if urdf is None:
        from atrv_description.urdf import robot_description
        urdf = robot_description()
    door = None
    for markers in (m for _, m in motion.scene):
        hinge = next((m for m in markers if m.ns == scene.HINGE), None)
        if hinge is not None:
            door = Pose2D(hinge.x_m, hinge.y_m, hinge.yaw_rad)
            break
    if door is None and profile is not None:
        door = _door_from_result(trial, motion, profile)
    return TrialView(trial, motion, profile, door, _box_size(urdf, 'base_link') or (1.16, 0.81),
                     urdf_joints(urdf))


# ---- drawing ---------------------------------------------------------------------------------
def _xy(points) -> tuple[list[float], list[float]]:
    return [p[0] for p in points], [p[1] for p in points]


def _cube_outline(m: RecordedMarker) -> list[tuple[float, float]]:
    centre = Pose2D(m.x_m, m.y_m, m.yaw_rad)
    hx, hy = m.scale[0] / 2, m.scale[1] / 2
    corners = ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))
    return [(p.x_m, p.y_m) for p in (centre.compose(Pose2D(x, y, 0.0)) for x, y in corners)]


def _static_scene(ax, view: TrialView, small: bool = False) -> None:
    """What does not move: the wall, the planned path, the predicted opening (from the last
    scene), or the wall from the profile when the bag has no scene."""
    markers = view.scenes[-1] if view.scenes else []
    width = 0.8 if small else 1.2
    drew_wall = False
    for m in markers:
        if m.ns == scene.WALL and m.kind == MARKER_CUBE:
            ax.fill(*_xy(_cube_outline(m)), color='0.6', zorder=1)
            drew_wall = True
        elif m.ns == scene.PATH and m.kind == MARKER_LINE_STRIP:
            ax.plot(*_xy(m.points), color='tab:orange', linestyle='--', linewidth=width,
                    label=None if small else 'planned path', zorder=2)
        elif m.ns == scene.PREDICTED and m.kind == MARKER_LINE_STRIP and not small:
            ax.plot(*_xy(m.points), color='tab:green', linewidth=0.8, linestyle=':',
                    label='predicted opening', zorder=2)
    if not drew_wall and view.profile is not None and view.door_in_odom is not None:
        for a, b in scene.wall_segments(view.profile, view.door_in_odom):
            ax.plot([a[0], b[0]], [a[1], b[1]], color='0.5', linewidth=3, zorder=1)


def _limits(view: TrialView) -> tuple[tuple[float, float], tuple[float, float]]:
    xs = [p.x_m for p in view.base] or [0.0]
    ys = [p.y_m for p in view.base] or [0.0]
    if view.door_in_odom is not None and view.profile is not None:
        for opening in ((0.0, 0.5) if view.is_drawer else (0.0, math.pi / 2)):
            for x, y in view.leaf_xy(opening):
                xs.append(x)
                ys.append(y)
    pad = 1.0
    cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
    half = max(max(xs) - min(xs), max(ys) - min(ys)) / 2 + pad
    return (cx - half, cx + half), (cy - half, cy + half)


def write_gif(fig, moving: Sequence, update, times: Sequence[float], path: Path,
              fps: float = GIF_FPS) -> None:
    """An animated GIF of `fig`, `update(t)` before each frame. The axes, ticks, labels and
    the static scene are drawn once; each frame redraws only the `moving` artists over that
    background (blitting), about ten times faster than redrawing the figure per frame, and
    Pillow (matplotlib's own dependency, the writer behind its PillowWriter) writes the file."""
    from PIL import Image

    canvas = fig.canvas
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for t_s in times:
        canvas.restore_region(background)
        update(t_s)
        for artist in moving:
            fig.draw_artist(artist)
        width, height = canvas.get_width_height()
        frames.append(Image.frombuffer('RGBA', (width, height),
                                       bytes(canvas.buffer_rgba())).convert('RGB'))
    # one palette for all frames (the last shows every artist), so each frame stores only
    # what changed since the one before
    palette = frames[-1].quantize(colors=48)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    frames[0].save(path, save_all=True, append_images=frames[1:],
                   duration=int(round(1000 / fps)), loop=0)


class TopDown:
    """The moving parts of one top-down axes; `show(t)` puts them where they were at t."""

    def __init__(self, ax, view: TrialView, small: bool = False) -> None:
        self.view, self.ax = view, ax
        _static_scene(ax, view, small)
        lw = 0.8 if small else 1.5
        self.track, = ax.plot([], [], color='tab:blue', linewidth=0.6 if small else 0.8,
                              alpha=0.6, label=None if small else 'base track')
        self.footprint, = ax.plot([], [], color='tab:red', linewidth=lw,
                                  label=None if small else 'base')
        self.arm, = ax.plot([], [], color='k', linewidth=lw, marker='o',
                            markersize=1.5 if small else 3, label=None if small else 'arm')
        self.true_leaf, = ax.plot([], [], color='saddlebrown', linewidth=lw,
                                  label=None if small else 'door (true)')
        self.est_leaf, = ax.plot([], [], color='tab:purple', linewidth=lw, linestyle='--',
                                 label=None if small else 'door (estimate)')
        self.moving = [self.track, self.footprint, self.arm, self.true_leaf, self.est_leaf]
        xlim, ylim = _limits(view)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect('equal')
        if small:
            ax.set_xticks([])
            ax.set_yticks([])
        else:
            ax.set_xlabel('x (m, odom)')
            ax.set_ylabel('y (m, odom)')
            ax.legend(loc='upper right', fontsize=6, framealpha=0.7)

    def show(self, t_s: float) -> None:
        v = self.view
        upto = bisect.bisect_right(v.base_t, t_s)
        self.track.set_data([p.x_m for p in v.base[:upto]], [p.y_m for p in v.base[:upto]])
        self.footprint.set_data(*_xy(v.footprint_xy(t_s)))
        self.arm.set_data(*_xy(v.arm_xy(t_s)))
        self.true_leaf.set_data(*_xy(v.leaf_xy(v.truth(t_s))))
        estimate = v.estimate(t_s)
        self.est_leaf.set_data(*_xy(v.leaf_xy(estimate if estimate is not None
                                              else (0.0 if v.truth(t_s) is None else None))))


def _angle_panel(ax, view: TrialView):
    """Door angle (estimate and truth) over time with a cursor; returns the cursor line."""
    t = view.trial
    conv = (lambda vs: list(vs)) if view.is_drawer else (
        lambda vs: [math.degrees(v) for v in vs])
    if t.door_true.value:
        ax.plot(t.door_true.t_s, conv(t.door_true.value), color='saddlebrown', label='true')
    if t.door_estimate.value:
        ax.plot(t.door_estimate.t_s, conv(t.door_estimate.value), color='tab:purple',
                linestyle='--', label='estimate')
    ax.set_xlabel('time since trial start (s)')
    ax.set_ylabel('drawer opening (m)' if view.is_drawer else 'door angle (deg)')
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc='upper left')
    return ax.axvline(0.0, color='k', linewidth=0.8)


def frame_times(view: TrialView, max_frames: int = MAX_FRAMES) -> list[float]:
    """Frame times over the trial: every MIN_FRAME_STEP_S through the pull (drive_away to the
    end of release, where everything happens in a second or two), the rest of the budget
    spread evenly over the approach and the end."""
    start, end = view.span_s()
    window = analysis.drive_window(view.trial)
    lo = hi = start
    dense: list[float] = []
    if window is not None:
        release_end = next((t for t, p in view.trial.phases if t > window[1]), end)
        lo, hi = max(start, window[0] - 0.3), min(end, release_end)
        n = min(max_frames // 2, int((hi - lo) / MIN_FRAME_STEP_S) + 1) if hi > lo else 0
        dense = [lo + i * (hi - lo) / max(1, n - 1) for i in range(n)]
    if not dense:
        lo = hi = start
    outside = (lo - start) + (end - hi)
    rest = max(2, max_frames - len(dense))
    step = max(MIN_FRAME_STEP_S, outside / max(1, rest - 1))
    sparse = [start + i * step for i in range(int((lo - start) / step) + 1)
              if start + i * step < lo or not dense]
    sparse += [end - i * step for i in range(int((end - hi) / step) + 1)
               if end - i * step > hi]
    return sorted({round(t, 3) for t in sparse + dense})


@dataclass(frozen=True)
class Pictures:
    gif: Path
    frames: int
    key_moments: Path


def replay_pictures(view: TrialView, out_dir: Path | str,
                    max_frames: int = MAX_FRAMES) -> Pictures:
    """`<bag>_replay.gif` and `<bag>_key_moments.png` of one trial in `out_dir`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = view.trial.path.stem
    outcome = analysis.outcome_of(view.trial)

    fig, (ax_top, ax_angle) = plt.subplots(1, 2, figsize=FIGSIZE_IN, dpi=GIF_DPI,
                                           gridspec_kw={'width_ratios': [1.1, 1.0]})
    top = TopDown(ax_top, view)
    cursor = _angle_panel(ax_angle, view)
    title = fig.suptitle(' ')
    times = frame_times(view, max_frames)
    fig.tight_layout()

    def update(t_s: float) -> None:
        top.show(t_s)
        cursor.set_xdata([t_s, t_s])
        title.set_text(f'{stem}: {outcome}   t = {t_s:5.1f} s   phase {view.phase(t_s)}')

    gif = out_dir / f'{stem}_replay.gif'
    write_gif(fig, [*top.moving, cursor, title], update, times, gif)
    plt.close(fig)

    keys = view.key_times() or [('end', view.span_s()[1])]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.6 * len(keys), 3.8), squeeze=False)
    for ax, (label, t_s) in zip(axes[0], keys):
        TopDown(ax, view, small=False).show(t_s)
        ax.set_title(f'{label}: t = {t_s:.1f} s\n{_angles_text(view, t_s)}', fontsize=9)
    for ax in axes[0][1:]:
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
    fig.suptitle(f'{stem}: {outcome}', fontsize=10)
    fig.tight_layout()
    png = out_dir / f'{stem}_key_moments.png'
    fig.savefig(png, dpi=90, bbox_inches='tight')
    plt.close(fig)
    return Pictures(gif, len(times), png)


def _angles_text(view: TrialView, t_s: float) -> str:
    def text(value: float | None) -> str:
        if value is None:
            return 'n/a'
        return f'{value * 100:.1f} cm' if view.is_drawer else f'{math.degrees(value):.1f} deg'
    return f'true {text(view.truth(t_s))}, estimate {text(view.estimate(t_s))}'


def sweep_sheet(entries: Sequence[analysis.Trial | analysis.NotRun], out_png: Path | str,
                title: str = '') -> Path:
    """Small multiples of a sweep: one panel per start pose (rows theta3(0), columns gamma),
    the base's track and the door at the end, the frame coloured by the outcome."""
    def key(entry) -> tuple[float, float]:
        if isinstance(entry, analysis.NotRun):
            return entry.theta3_0_rad, entry.gamma_rad
        return analysis.trial_pose(entry) or (math.nan, math.nan)

    poses = [key(e) for e in entries]
    thetas = sorted({round(math.degrees(t)) for t, _ in poses if math.isfinite(t)})
    gammas = sorted({round(math.degrees(g)) for _, g in poses if math.isfinite(g)})
    rows, cols = max(1, len(thetas)), max(1, len(gammas))
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.2 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_visible(False)
    for entry, (t3, g) in zip(entries, poses):
        if not (math.isfinite(t3) and math.isfinite(g)):
            continue
        ax = axes[thetas.index(round(math.degrees(t3)))][gammas.index(round(math.degrees(g)))]
        ax.set_visible(True)
        pose_text = f'θ3(0) {math.degrees(t3):.0f}°, γ {math.degrees(g):.0f}°'
        if isinstance(entry, analysis.NotRun):
            outcome = 'not run'
            ax.set_xticks([])
            ax.set_yticks([])
            ax.text(0.5, 0.5, 'not run', ha='center', va='center', transform=ax.transAxes,
                    fontsize=8, color='0.4')
        else:
            outcome = analysis.outcome_of(entry)
            view = trial_view(entry.path, entry)
            TopDown(ax, view, small=True).show(view.span_s()[1])
        ax.set_title(f'{pose_text}\n{outcome}', fontsize=7)
        for spine in ax.spines.values():
            spine.set_edgecolor(OUTCOME_COLOURS.get(outcome, 'tab:red'))
            spine.set_linewidth(2.5)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=80, bbox_inches='tight')
    plt.close(fig)
    return out_png
