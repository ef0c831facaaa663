"""
PNG figures of a run, after the paper's Figs. 7-17 (list in docs/interfaces.md).

Every figure shades the cut windows (or a weld's phases) and names them, in its
legend or its title, and labels its axes with units. Observer errors are drawn
signed, as their min / max per 10 ms window, on a symmetric log scale (they span
several decades between entry and steady cut), one axis per case and joint, with
the paper's level as a line; each case names its tuning.
"""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core import metrics  # noqa: E402
from ..core.robot import forward_kinematics_array, RobotModel  # noqa: E402
from .analysis import PAPER  # noqa: E402

FIGURES = {
    'tool_path.png': 'arm, tool path zoomed on the workpiece or seam, deviation (Fig. 7)',
    'tool_error.png': 'tool tracking error along and across the path (Fig. 8)',
    'joint_positions.png': 'link positions and references (Fig. 9)',
    'joint_velocities.png': 'link velocities and references (Fig. 11)',
    'observer_q_error.png': 'observer error of the link positions, per case (Figs. 10, 15)',
    'observer_qd_error.png': 'observer error of the link velocities, per case (Figs. 12, 16)',
    'observer_force_error.png': 'observer error of the process force, per case (Figs. 14, 17)',
    'process_force.png': 'true and estimated process force, every case (Fig. 13)',
}
# a weld's figure besides (process_model fsw)
FSW_FIGURES = {
    'fsw_phases.png': 'FSW phases: measured axial force, true and estimated in-plane force '
                      '(along and across the seam), tool error',
}
PHASE_SHADES = {'plunge': '0.80', 'dwell': '0.88', 'weld': '0.95', 'retract': '0.80'}
AXIS_COLOURS = ('tab:blue', 'tab:orange')
ENVELOPE_S = 0.01   # window of the observer-error envelopes
SHEET_MARGIN_M = 0.02   # a weld's sheets, drawn past the seam (not in the scenario)


SHADES = {'entry': '0.85', 'steady_cut': '0.93', **PHASE_SHADES}


def _shade(ax, windows, legend=True):
    """
    Shade the cut windows (milling) or the weld's phases.

    ``legend``: each shade is named in the legend ('shaded: entry'); else the caller
    names them in its title (:func:`_shaded_names`), where a legend per axes repeated them.
    """
    for name, colour in SHADES.items():
        if name in windows:
            ax.axvspan(*windows[name], color=colour, zorder=0, lw=0,
                       label=f"shaded: {name.replace('_', ' ')}" if legend else None)


def _shaded_names(windows) -> str:
    """Return 'shaded: entry, steady cut' for the shaded windows present, for a title."""
    return 'shaded: ' + ', '.join(n.replace('_', ' ') for n in SHADES if n in windows)


def _finish(fig, out_dir, name):
    if not fig.legends:
        fig.tight_layout()
    path = Path(out_dir) / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _envelope(ax, t_s, err, colour):
    """Draw the min / max of ``err`` per ENVELOPE_S window as a band: sign and shape stay."""
    dt = float(t_s[1] - t_s[0]) if len(t_s) > 1 else ENVELOPE_S
    n = max(1, int(round(ENVELOPE_S / dt)))
    pad = (-len(err)) % n
    blocks = np.pad(err, (0, pad), mode='edge').reshape(-1, n)
    t_mid = np.pad(t_s, (0, pad), mode='edge').reshape(-1, n).mean(axis=1)
    ax.fill_between(t_mid, blocks.min(axis=1), blocks.max(axis=1), color=colour, alpha=0.45,
                    lw=0, step='mid', label=f'min / max per {ENVELOPE_S * 1e3:.0f} ms')
    ax.plot(t_mid, blocks.mean(axis=1), color=colour, lw=0.7, label='window mean')


def symlog_threshold(level_key: str) -> float:
    """
    Return the linear threshold of the symlog axes of one quantity (``PAPER`` key).

    One rule for every case's panel, whatever its data, so that panels compare: the
    decade at or below a tenth of the smallest level the paper states for the quantity
    over all its cases (q 1e-8 rad, qd 1e-5 rad/s, F 0.1 N). A threshold from each
    panel's own level or data gave identical estimates 0.1 N in one case and 0.01 N in
    the other (the paper claims nothing for quantized_fd_speed).
    """
    levels = [v[level_key] for v in PAPER.values() if isinstance(v, dict) and level_key in v]
    return float(10.0 ** np.floor(np.log10(min(levels) / 10.0)))


def _symlog(ax, err, level, linthresh):
    """Symmetric log scale, linear inside +-``linthresh`` (:func:`symlog_threshold`)."""
    ax.set_yscale('symlog', linthresh=linthresh, linscale=1.0)
    ax.axhspan(-linthresh, linthresh, color='none', ec='0.6', ls=':', lw=0.6)
    bound = max(float(np.max(np.abs(err))), level or 0.0, 10.0 * linthresh) * 2.0
    ax.set_ylim(-bound, bound)


def _legend_above(fig, axes):
    """One legend for the figure, above the axes, so it covers no data."""
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels and not lab.startswith('_'):
                handles.append(h)
                labels.append(lab)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.legend(handles, labels, loc='upper center', ncol=len(labels), fontsize=8,
               bbox_to_anchor=(0.5, 0.955), frameon=False)


def _legend_over(ax):
    """Put the axes' legend in one row just above them (inside, it covered the estimate)."""
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8,
              frameon=False, borderaxespad=0.2)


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
    model = RobotModel(scenario.plant_robot)        # the true tool: the plant's robot
    t_s = history.t_s
    x = history.state
    tool = forward_kinematics_array(model, x[:, :2])
    ref = np.array([scenario.path.tool_reference(float(t))[0] for t in t_s])
    paths = []

    fig = _tool_path_figure(model, scenario, t_s, x, tool, ref, windows)
    paths.append(finish(fig, 'tool_path.png'))

    along, across = metrics.tool_errors(model, x[:, :2], scenario.path, t_s)
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, err, name in zip(axes, (along, across), ('along the path', 'across the path')):
        _shade(ax, windows, legend=False)
        ax.plot(t_s, err * 1e3, lw=0.7)
        ax.set_ylabel(f'{name} (mm)')
        ax.grid(alpha=0.3)
    axes[0].set_title(f'Tool tracking error, real minus desired ({_shaded_names(windows)})')
    axes[-1].set_xlabel('time (s)')
    paths.append(finish(fig, 'tool_error.png'))

    for name, col, ref_col, unit, title in (
            ('joint_positions.png', 0, history.q_ref, 'rad', 'Link positions q'),
            ('joint_velocities.png', 2, history.qd_ref, 'rad/s', 'Link velocities qd')):
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for axis, ax in enumerate(axes):
            _shade(ax, windows, legend=False)
            ax.plot(t_s, ref_col[:, axis], 'k--', lw=0.8, label='reference')
            ax.plot(t_s, x[:, col + axis], color=AXIS_COLOURS[axis], lw=0.7, label='true')
            ax.set_ylabel(f'joint{axis + 1} ({unit})')
            ax.grid(alpha=0.3)
            ax.legend(loc='best', fontsize=8)
        axes[0].set_title(f'{title} ({_shaded_names(windows)})')
        axes[-1].set_xlabel('time (s)')
        paths.append(finish(fig, name))

    truth = {'q': x[:, 0:2], 'qd': x[:, 2:4], 'F': history.force[:, :2]}
    for name, key, index, unit, level, columns in (
            ('observer_q_error.png', 'q', 0, 'rad', 'q_err_rad', ('joint1', 'joint2')),
            ('observer_qd_error.png', 'qd', 1, 'rad/s', 'qd_err_rad_s', ('joint1', 'joint2')),
            ('observer_force_error.png', 'F', 2, 'N', 'force_err_n', ('F_x', 'F_y'))):
        fig, axes = plt.subplots(len(estimates), 2, figsize=(12, 2.5 * len(estimates) + 0.8),
                                 sharex=True, squeeze=False)
        for row, (case, est) in enumerate(estimates.items()):
            paper = PAPER.get(case, {}).get(level)
            for axis, ax in enumerate(axes[row]):
                _shade(ax, windows)
                err = est[index][:, axis] - truth[key][:, axis]
                _envelope(ax, t_s, err, AXIS_COLOURS[axis])
                if paper:
                    ax.axhline(paper, color='k', ls='--', lw=0.8, label="paper's level")
                    ax.axhline(-paper, color='k', ls='--', lw=0.8)
                _symlog(ax, err, paper, symlog_threshold(level))
                ax.set_ylabel(f'{columns[axis]} error ({unit})', fontsize=8)
                ax.set_title(f'{named(case)}: {columns[axis]}'
                             + (f' (paper {paper:.0e} {unit})' if paper else
                                ' (paper: no claim)'), fontsize=9)
                ax.grid(alpha=0.3, which='major')
        for ax in axes[-1]:
            ax.set_xlabel('time (s)')
        what = {'q': 'link position', 'qd': 'link velocity', 'F': 'process force'}[key]
        fig.suptitle(f'Observer error of the {what}, estimate minus truth: min / max per '
                     f'{ENVELOPE_S * 1e3:.0f} ms (symmetric log scale, linear inside the '
                     'dotted band)', fontsize=10)
        _legend_above(fig, axes)
        paths.append(finish(fig, name))

    fig, axes = plt.subplots(len(estimates), 2, figsize=(12, 2.5 * len(estimates) + 0.8),
                             sharex=True, squeeze=False)
    for row, (case, est) in enumerate(estimates.items()):
        for axis, ax in enumerate(axes[row]):
            _shade(ax, windows)
            true = history.force[:, axis]
            ax.plot(t_s, est[2][:, axis], color='tab:green', lw=0.6, label='estimated')
            ax.plot(t_s, true, 'k', lw=0.9, label='true')
            span = max(float(np.ptp(true)), 1.0)
            lo, hi = float(true.min()) - 0.5 * span, float(true.max()) + 0.5 * span
            e_lo, e_hi = float(est[2][:, axis].min()), float(est[2][:, axis].max())
            clipped = ''
            if e_lo < lo or e_hi > hi:
                ax.set_ylim(lo, hi)   # the true force stays readable; the title says so
                clipped = f' (estimate clipped: {e_lo:.3g} .. {e_hi:.3g} N)'
            ax.set_ylabel(f"F_{'xy'[axis]} (N)")
            ax.set_title(f"{named(case)}: F_{'xy'[axis]}{clipped}", fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.suptitle('Force of the robot on the workpiece (base_link axes), true and estimated, '
                 'every case', fontsize=10)
    _legend_above(fig, axes)
    paths.append(finish(fig, 'process_force.png'))
    if history.axial_force is not None:
        paths.append(finish(_fsw_figure(history, scenario, estimates, windows, along, across,
                                        named(scenario.encoder_case)), 'fsw_phases.png'))
    return paths


def _workpiece(ax, scenario, scale=1.0):
    """
    Draw the stock (milling) or the two sheets and their seam (fsw) in ``ax``, lengths x scale.

    A weld's scenario gives the seam (its path line) but no sheet size: the sheets are
    drawn SHEET_MARGIN_M past each end and to each side, the label says so.
    """
    if scenario.process_model == 'milling':
        wp = scenario.workpiece
        ef, en = np.array(wp.line_direction), np.array(wp.side_normal())
        o = np.array(wp.line_origin_m)
        corners = [o + s * ef + n * en for s, n in (
            (wp.stock_start_m, wp.edge_offset_m), (wp.stock_end_m, wp.edge_offset_m),
            (wp.stock_end_m, wp.edge_offset_m + wp.stock_depth_m),
            (wp.stock_start_m, wp.edge_offset_m + wp.stock_depth_m))]
        ax.add_patch(plt.Polygon(np.array(corners) * scale, color='0.8', label='stock'))
    elif scenario.process_model == 'fsw':
        ef = np.array(scenario.path.line_direction)
        en = np.array((-ef[1], ef[0]))
        o = np.array(scenario.path.line_origin_m)
        m, length = SHEET_MARGIN_M, scenario.path.length_m
        for side, colour, label in ((1.0, '0.86', f'sheets ({m * 1e3:.0f} mm drawn each side)'),
                                    (-1.0, '0.78', None)):
            corners = [o + s * ef + side * n * en for s, n in
                       ((-m, 0.0), (length + m, 0.0), (length + m, m), (-m, m))]
            ax.add_patch(plt.Polygon(np.array(corners) * scale, color=colour, lw=0,
                                     label=label))
        ends = np.array([o, o + length * ef]) * scale
        ax.plot(ends[:, 0], ends[:, 1], color='tab:brown', lw=3.0, alpha=0.5, zorder=1,
                label=f'seam ({length * 1e3:.0f} mm)')


def _tool_path_figure(model, scenario, t_s, x, tool, ref, windows):
    """
    Fig. 7: the arm, and the tool path at its own scale, and its deviation from the desired.

    The left panel draws the arm poses at base_link scale (named in the legend, not in
    labels: the tool ends of the poses lie millimetres apart and labels there overlapped);
    the middle one the desired and real tool path in mm with the workpiece (a weld's seam
    is 3 mm long in 2 s, invisible at arm scale); the right one real minus desired.
    """
    fig, (ax, near, dev_ax) = plt.subplots(1, 3, figsize=(16, 5.5),
                                           gridspec_kw={'width_ratios': (1.0, 1.0, 1.1)})
    _workpiece(ax, scenario)
    poses = [(0, 'start')]
    if 'whole_cut' in windows:
        poses.append((int(np.searchsorted(t_s, windows['whole_cut'][0])), 'first contact'))
    elif 'weld' in windows:
        poses.append((int(np.searchsorted(t_s, windows['weld'][0])), 'weld starts'))
    poses.append((len(t_s) - 1, 'end'))
    for (k, phase), grey, style in zip(poses, ('0.15', '0.45', '0.7'), ('-', '--', ':')):
        q1 = x[k, 0]
        elbow = (model.l1 * np.cos(q1), model.l1 * np.sin(q1))
        ax.plot([0.0, elbow[0], tool[k, 0]], [0.0, elbow[1], tool[k, 1]], 'o', ls=style,
                color=grey, lw=2, ms=4, label=f'arm at t = {t_s[k]:.2f} s, {phase}')
    for a, scale in ((ax, 1.0), (near, 1e3)):
        a.plot(ref[:, 0] * scale, ref[:, 1] * scale, 'k--', lw=1.0, label='desired X_d',
               zorder=3)
        a.plot(tool[:, 0] * scale, tool[:, 1] * scale, color='tab:red', lw=0.8,
               label='real X_l (link side)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title('Arm and tool path in base_link')
    ax.legend(loc='upper left', fontsize=8)   # the arm reaches down and right

    _workpiece(near, scenario, 1e3)
    both = np.vstack([ref, tool]) * 1e3
    centre = 0.5 * (both.min(axis=0) + both.max(axis=0))
    half = 0.5 * float(np.max(np.ptp(both, axis=0)))
    radius_mm = 1e3 * (0.5 * scenario.fsw.shoulder_diameter_m if scenario.process_model == 'fsw'
                       else scenario.milling.tool_radius_m)
    near.add_patch(plt.Circle(tool[-1] * 1e3, radius_mm, fill=False, color='tab:red', lw=0.8,
                              ls=':', label=f'tool at the end ({2 * radius_mm:g} mm)'))
    near.plot(*(tool[-1] * 1e3), 'o', color='tab:red', ms=4)
    # square limits (equal aspect, no datalim fight): the path and the tool at the end
    half = max(1.15 * half, radius_mm + 1.0)
    near.set_xlim(centre[0] - half, centre[0] + half)
    near.set_ylim(centre[1] - half, centre[1] + half)
    near.set_aspect('equal', adjustable='box')
    near.set_xlabel('x (mm)')
    near.set_ylabel('y (mm)')
    near.set_title('Tool path, zoomed (mm)')
    near.grid(alpha=0.3)

    ex, ey = scenario.path.line_direction
    s_along = (ref[:, 0] - ref[0, 0]) * ex + (ref[:, 1] - ref[0, 1]) * ey
    dev = tool - ref
    dev_ax.plot(s_along * 1e3, (-dev[:, 0] * ey + dev[:, 1] * ex) * 1e3, color='tab:red',
                lw=0.8, label='across (left normal)')
    dev_ax.plot(s_along * 1e3, (dev[:, 0] * ex + dev[:, 1] * ey) * 1e3, color='tab:blue',
                lw=0.8, label='along')
    if 'whole_cut' in windows:
        w = windows['whole_cut']
        dev_ax.axvspan(s_along[np.searchsorted(t_s, w[0])] * 1e3,
                       s_along[min(np.searchsorted(t_s, w[1]), len(t_s) - 1)] * 1e3,
                       color='0.92', zorder=0, lw=0, label='in contact')
    dev_ax.set_xlabel('distance along the tool line (mm)')
    dev_ax.set_ylabel('real minus desired (mm)')
    dev_ax.set_title('Deviation from the desired path')
    dev_ax.grid(alpha=0.3)
    dev_ax.legend(loc='best', fontsize=8)
    # the zoom's legend below the panels (a figure legend: _finish leaves this layout):
    # inside, it covered the stock or the seam
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    fig.legend(*near.get_legend_handles_labels(), loc='lower center', ncol=5, fontsize=8,
               frameon=False)
    return fig


def _fsw_figure(history, scenario, estimates, windows, along, across, label):
    """Draw the weld on one page: phases, measured axial force, in-plane forces, tool error."""
    t_s = history.t_s
    ex, ey = scenario.path.line_direction
    # along the seam and toward its left normal, as the tool errors
    basis = np.array([[ex, ey], [-ey, ex]])
    true = history.force @ basis.T
    est = estimates[scenario.encoder_case][2] @ basis.T
    fig, axes = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True)
    for ax in axes:
        _shade(ax, windows, legend=False)   # named above the top axes
        ax.grid(alpha=0.3)
    for name, (t0, t1) in windows.items():
        axes[0].text(0.5 * (t0 + t1), 1.02, name, transform=axes[0].get_xaxis_transform(),
                     ha='center', va='bottom', fontsize=8)
    axes[0].plot(t_s, -history.axial_force, color='tab:purple', lw=0.9)
    axes[0].set_ylabel('axial force -F_z (N)\n(measured)')
    for ax, col, what in ((axes[1], 0, 'along the seam'), (axes[2], 1, 'across (left)')):
        span = max(float(np.ptp(true[:, col])), 5.0)
        lo, hi = float(true[:, col].min()) - 0.6 * span, float(true[:, col].max()) + 0.6 * span
        e_lo, e_hi = float(est[:, col].min()), float(est[:, col].max())
        # the true force stays readable; the legend gives the range cut off, as process_force
        clipped = f'; clipped: {e_lo:.3g} .. {e_hi:.3g} N' if e_lo < lo or e_hi > hi else ''
        ax.plot(t_s, est[:, col], color='tab:green', lw=0.5,
                label=f'estimated ({label}{clipped})')
        ax.plot(t_s, true[:, col], 'k', lw=0.9, label='true')
        ax.set_ylabel(f'F {what} (N)')
        ax.set_ylim(lo, hi)
        _legend_over(ax)
    axes[3].plot(t_s, along * 1e3, color='tab:blue', lw=0.8, label='along')
    axes[3].plot(t_s, across * 1e3, color='tab:red', lw=0.8, label='across')
    axes[3].set_ylabel('tool error (mm)\nreal minus desired')
    _legend_over(axes[3])
    axes[3].set_xlabel('time (s)')
    axes[0].set_title(f'{scenario.name}: friction stir welding phases (shaded)', pad=16)
    fig.tight_layout()
    return fig
