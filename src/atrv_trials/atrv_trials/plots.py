"""Plots of the kinematic analysis: success maps (the paper's Fig. 5) and the curve families of
its Figs. 3-4. matplotlib with the Agg backend (no display), degrees on the axes, one PNG per
figure. ROS-free."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from door_opening_behavior.kinematics import DoorModel, DrawerModel  # noqa: E402
from door_opening_behavior.planner import SuccessMap, grid  # noqa: E402


def _opening_scale(model: DoorModel | DrawerModel) -> tuple[float, str]:
    return (180.0 / math.pi, 'max opening (deg)') if model.kind == 'door' else \
        (100.0, 'max opening (cm)')


def _degrees(angle_rad: float, angle_sign: float = 1.0) -> str:
    """Whole degrees, as a left-hinged door's own when `angle_sign` is -1 (-0.0 shows as 0)."""
    return f'{angle_sign * math.degrees(angle_rad) + 0.0:.0f}'


def _save(fig, path: str | Path, lines_ax=None) -> Path:
    """Lay out, write and close `fig`; `lines_ax`, a line plot's axes, gets a light grid and a
    legend first."""
    if lines_ax is not None:
        lines_ax.grid(True, alpha=0.3)
        lines_ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_success_map(smap: SuccessMap, model: DoorModel | DrawerModel, name: str,
                     path: str | Path) -> Path:
    """Max opening over (theta3(0), gamma) with the success region outlined and hatched out."""
    scale, label = _opening_scale(model)
    t3 = np.degrees(smap.theta3_rad)
    g = np.degrees(smap.gamma_rad)
    opening = smap.result.max_opening * scale
    feasible = smap.feasible
    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=110)
    mesh = ax.pcolormesh(g, t3, opening, shading='nearest', cmap='viridis')
    fig.colorbar(mesh, ax=ax, label=label)
    if feasible.any() and not feasible.all():
        ax.contour(g, t3, feasible.astype(float), levels=[0.5], colors='white',
                   linewidths=2.0)
    ax.contourf(g, t3, (~feasible).astype(float), levels=[0.5, 1.5], colors='none',
                hatches=['//'])
    threshold = model.success_rad * scale
    unit = 'deg' if model.kind == 'door' else 'cm'
    ax.set_title(f'{name}: success (unhatched, white outline) = opening >= '
                 f'{threshold:.1f} {unit}\n{int(feasible.sum())} of {feasible.size} start poses',
                 fontsize=10)
    ax.set_xlabel('path angle gamma (deg)')
    ax.set_ylabel('initial theta3 (deg)')
    ax.set_xlim(g.min(), g.max())
    ax.set_ylim(t3.min(), t3.max())
    return _save(fig, path)


def plot_curves(model: DoorModel | DrawerModel, name: str, family: str, path: str | Path,
                step_rad: float = math.radians(1.0),
                levels_rad: tuple[float, ...] = tuple(math.radians(v) for v in (0, 30, 60, 90)),
                angle_sign: float = 1.0) -> Path:
    """Fig. 3 (family 'theta3': opening vs theta3(0), one line per constant gamma) or Fig. 4
    (family 'gamma': opening vs gamma, one line per constant theta3(0)). `angle_sign` -1
    labels the angles as a left-hinged door's own (the mirror image of the model's)."""
    if family not in ('theta3', 'gamma'):
        raise ValueError(f"family must be 'theta3' or 'gamma', got {family!r}")
    scale, label = _opening_scale(model)
    axis = grid(step_rad)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for level in levels_rad:
        if family == 'theta3':
            res = model.straight_arrays(axis, np.full(axis.shape, level))
            tag = f'gamma = {_degrees(level, angle_sign)} deg'
        else:
            res = model.straight_arrays(np.full(axis.shape, level), axis)
            tag = f'theta3(0) = {_degrees(level, angle_sign)} deg'
        ax.plot(angle_sign * np.degrees(axis), res.max_opening * scale, label=tag)
    ax.axhline(model.success_rad * scale, color='grey', linestyle='--', linewidth=1,
               label='success threshold')
    ax.set_xlabel('initial theta3 (deg)' if family == 'theta3' else 'path angle gamma (deg)')
    ax.set_ylabel(label)
    ax.set_title(f'{name}: predicted max opening, constant '
                 f'{"path angle" if family == "theta3" else "initial position"} lines',
                 fontsize=10)
    return _save(fig, path, lines_ax=ax)


def plot_corrected_path(model: DoorModel | DrawerModel, result, name: str,
                        path: str | Path, straight_travel_m: float | None = None,
                        angle_sign: float = 1.0) -> Path:
    """Top view of a course-corrected platform path next to the straight one (door frame);
    `angle_sign` -1 draws it in a left-hinged door's own frame (X and the angles mirrored)."""
    fig, ax = plt.subplots(figsize=(5.6, 5.2), dpi=110)
    rows = result.path
    ax.plot(angle_sign * rows[:, 1], rows[:, 2], label='corrected platform path')
    x0, y0, _ = model.start_pose(result.theta3_0_rad, result.gamma_rad)
    if straight_travel_m is None:
        straight_travel_m = model.predict_straight(result.theta3_0_rad,
                                                   result.gamma_rad).travel_m
    g = result.gamma_rad
    ax.plot([angle_sign * x0, angle_sign * (x0 - straight_travel_m * math.sin(g))],
            [y0, y0 + straight_travel_m * math.cos(g)], '--', label='straight path')
    if model.kind == 'door':
        final, d = result.max_opening, angle_sign * model.radius_m
        ax.plot([0, d], [0, 0], color='k', linewidth=3, label='door shut')
        ax.plot([0, d * math.cos(final)], [0, model.radius_m * math.sin(final)],
                color='k', alpha=0.4, linewidth=3, label='door at the end')
    ax.set_aspect('equal')
    ax.set_xlabel('X (m, door frame)')
    ax.set_ylabel('Y (m, pull side)')
    ax.set_title(f'{name}: theta3(0) = {_degrees(result.theta3_0_rad, angle_sign)} deg, '
                 f'gamma = {_degrees(result.gamma_rad, angle_sign)} deg', fontsize=10)
    return _save(fig, path, lines_ax=ax)
