"""
PNG figures of a run, after the paper's Figs. 7-17 (list in docs/interfaces.md).

Every figure shades the cut windows, labels its axes with units and uses a log
scale for error magnitudes, which span several decades between entry and
steady cut.
"""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core import metrics  # noqa: E402
from ..core.robot import forward_kinematics_array, RobotModel  # noqa: E402

FIGURES = {
    'tool_path.png': 'desired and real tool path in the plane (Fig. 7)',
    'tool_error.png': 'tool tracking error along and across the path (Fig. 8)',
    'joint_positions.png': 'link positions and references (Fig. 9)',
    'joint_velocities.png': 'link velocities and references (Fig. 11)',
    'observer_q_error.png': 'observer error of the link positions, per case (Figs. 10, 15)',
    'observer_qd_error.png': 'observer error of the link velocities, per case (Figs. 12, 16)',
    'observer_force_error.png': 'observer error of the process force, per case (Figs. 14, 17)',
    'process_force.png': 'true and estimated process force (Fig. 13)',
}
AXIS_COLOURS = ('tab:blue', 'tab:orange')


def _shade(ax, windows):
    colours = {'entry': '0.85', 'steady_cut': '0.93'}
    for name, colour in colours.items():
        if name in windows:
            ax.axvspan(*windows[name], color=colour, zorder=0, lw=0)


def _finish(fig, out_dir, name):
    fig.tight_layout()
    path = Path(out_dir) / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _log_error(ax, t_s, err, label, colour, floor):
    ax.semilogy(t_s, np.maximum(np.abs(err), floor), lw=0.6, color=colour, label=label)


def write_figures(history, scenario, estimates: dict, windows: dict, out_dir,
                  tunings: dict = None, progress=None) -> list:
    """
    Write every figure of :data:`FIGURES` into ``out_dir`` and return their paths.

    ``estimates`` maps a case name to its (est_q, est_qd, est_force) arrays; ``tunings``
    a case name to the label of the observer tuning it used (analysis.tuning_label),
    named beside the case in every figure. ``progress``: called with each figure's name
    as it is written.
    """
    tunings = tunings or {}

    def finish(fig, name):
        if progress:
            progress(name)
        return _finish(fig, out_dir, name)

    def named(case):
        return f'{case}, {tunings[case]}' if case in tunings else case

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = RobotModel(scenario.robot)
    t_s = history.t_s
    x = history.state
    tool = forward_kinematics_array(model, x[:, :2])
    ref = np.array([scenario.path.tool_reference(float(t))[0] for t in t_s])
    paths = []

    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11, 5.5))
    wp = scenario.workpiece
    if scenario.process_model == 'milling':
        ef, en = np.array(wp.line_direction), np.array(wp.side_normal())
        o = np.array(wp.line_origin_m)
        corners = [o + s * ef + n * en for s, n in (
            (wp.stock_start_m, wp.edge_offset_m), (wp.stock_end_m, wp.edge_offset_m),
            (wp.stock_end_m, wp.edge_offset_m + wp.stock_depth_m),
            (wp.stock_start_m, wp.edge_offset_m + wp.stock_depth_m))]
        ax.add_patch(plt.Polygon(corners, color='0.8', label='stock'))
    for k in np.linspace(0, len(t_s) - 1, 3).astype(int):
        q1 = x[k, 0]
        elbow = (model.l1 * np.cos(q1), model.l1 * np.sin(q1))
        ax.plot([0.0, elbow[0], tool[k, 0]], [0.0, elbow[1], tool[k, 1]], 'o-',
                color='0.45', lw=2, ms=4, label='arm' if k == 0 else None)
    ax.plot(ref[:, 0], ref[:, 1], 'k--', lw=1.0, label='desired X_d')
    ax.plot(tool[:, 0], tool[:, 1], color='tab:red', lw=0.8, label='real X_l (link side)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title('Tool path in base_link')
    ax.legend(loc='lower left', fontsize=8)
    ex, ey = scenario.path.line_direction
    s_along = (ref[:, 0] - ref[0, 0]) * ex + (ref[:, 1] - ref[0, 1]) * ey
    dev = tool - ref
    zoom.plot(s_along * 1e3, (-dev[:, 0] * ey + dev[:, 1] * ex) * 1e3, color='tab:red',
              lw=0.8, label='across (left normal)')
    zoom.plot(s_along * 1e3, (dev[:, 0] * ex + dev[:, 1] * ey) * 1e3, color='tab:blue',
              lw=0.8, label='along')
    contact = [(s_along[np.searchsorted(t_s, w[0])] * 1e3,
                     s_along[min(np.searchsorted(t_s, w[1]), len(t_s) - 1)] * 1e3)
                    for n, w in windows.items() if n == 'whole_cut']
    for lo, hi in contact:
        zoom.axvspan(lo, hi, color='0.92', zorder=0, lw=0, label='in contact')
    zoom.set_xlabel('distance along the tool line (mm)')
    zoom.set_ylabel('real minus desired (mm)')
    zoom.set_title('Deviation from the desired path')
    zoom.grid(alpha=0.3)
    zoom.legend(loc='best', fontsize=8)
    paths.append(finish(fig, 'tool_path.png'))

    along, across = metrics.tool_errors(model, x[:, :2], scenario.path, t_s)
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, err, name in zip(axes, (along, across), ('along the path', 'across the path')):
        _shade(ax, windows)
        ax.plot(t_s, err * 1e3, lw=0.7)
        ax.set_ylabel(f'{name} (mm)')
        ax.grid(alpha=0.3)
    axes[0].set_title('Tool tracking error, real minus desired (shaded: entry, steady cut)')
    axes[-1].set_xlabel('time (s)')
    paths.append(finish(fig, 'tool_error.png'))

    for name, col, ref_col, unit, title in (
            ('joint_positions.png', 0, history.q_ref, 'rad', 'Link positions q'),
            ('joint_velocities.png', 2, history.qd_ref, 'rad/s', 'Link velocities qd')):
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for axis, ax in enumerate(axes):
            _shade(ax, windows)
            ax.plot(t_s, ref_col[:, axis], 'k--', lw=0.8, label='reference')
            ax.plot(t_s, x[:, col + axis], color=AXIS_COLOURS[axis], lw=0.7, label='true')
            ax.set_ylabel(f'joint{axis + 1} ({unit})')
            ax.grid(alpha=0.3)
            ax.legend(loc='best', fontsize=8)
        axes[0].set_title(title)
        axes[-1].set_xlabel('time (s)')
        paths.append(finish(fig, name))

    truth = {'q': x[:, 0:2], 'qd': x[:, 2:4]}
    for name, key, index, unit, floor in (
            ('observer_q_error.png', 'q', 0, 'rad', 1e-12),
            ('observer_qd_error.png', 'qd', 1, 'rad/s', 1e-9)):
        fig, axes = plt.subplots(len(estimates), 1, figsize=(8, 2.4 * len(estimates)),
                                 sharex=True, squeeze=False)
        for ax, (case, est) in zip(axes[:, 0], estimates.items()):
            _shade(ax, windows)
            for axis in range(2):
                _log_error(ax, t_s, est[index][:, axis] - truth[key][:, axis],
                           f'joint{axis + 1}', AXIS_COLOURS[axis], floor)
            ax.set_ylabel(f'|error| ({unit})')
            ax.set_title(named(case), fontsize=9)
            ax.grid(alpha=0.3, which='both')
            ax.legend(loc='upper right', fontsize=8)
        axes[-1, 0].set_xlabel('time (s)')
        paths.append(finish(fig, name))

    fig, axes = plt.subplots(len(estimates), 1, figsize=(8, 2.4 * len(estimates)),
                             sharex=True, squeeze=False)
    for ax, (case, est) in zip(axes[:, 0], estimates.items()):
        _shade(ax, windows)
        _log_error(ax, t_s, np.linalg.norm(est[2] - history.force, axis=1), '||F_hat - F||',
                   'tab:red', 1e-6)
        ax.set_ylabel('|error| (N)')
        ax.set_title(named(case), fontsize=9)
        ax.grid(alpha=0.3, which='both')
        ax.legend(loc='upper right', fontsize=8)
    axes[-1, 0].set_xlabel('time (s)')
    paths.append(finish(fig, 'observer_force_error.png'))

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    case = scenario.encoder_case if scenario.encoder_case in estimates else next(iter(estimates))
    est = estimates[case]
    for axis, ax in enumerate(axes):
        _shade(ax, windows)
        ax.plot(t_s, est[2][:, axis], color='tab:green', lw=0.6,
                label=f'estimated ({named(case)})')
        ax.plot(t_s, history.force[:, axis], 'k', lw=0.9, label='true')
        ax.set_ylabel(f"F_{'xy'[axis]} (N)")
        ax.grid(alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    axes[0].set_title('Force of the robot on the workpiece (base_link axes)')
    axes[-1].set_xlabel('time (s)')
    paths.append(finish(fig, 'process_force.png'))
    return paths
