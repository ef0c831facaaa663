"""
The report's tool-path correction part: the recorded loop beside its counterpart.

A bag holds one loop. Its counterpart (the corrected loop for a bag of the paper's
loop, the paper's loop for a corrected bag) is run through the in-process core
loop from the bag's own scenario, which the graph reproduces bit for bit. Three
figures and a table: the signed tool error along and across the path of both
loops, the desired and real tool path at the entry, and the correction's offset of
the motor references (recomputed from the recorded forces with the run's
correction: the same arithmetic as the controller's).
"""

from dataclasses import replace
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.correction import PathCorrection  # noqa: E402
from ..core.metrics import tool_errors  # noqa: E402
from ..core.robot import forward_kinematics_array, RobotModel  # noqa: E402
from ..core.simulation import correction_source, simulate  # noqa: E402

FIGURES = {
    'correction_tool_error.png': 'tool error along and across the path, paper loop and '
                                 'corrected loop (signed, symmetric log scale)',
    'correction_entry_path.png': 'desired and real tool path at the tool entry, both loops',
    'correction_offset.png': "the correction's offset of the motor references, per joint",
}
LABELS = {'none': "paper's loop (no correction)", 'estimated': 'corrected from the estimates',
          'truth': 'corrected from the TRUE force (upper bound)'}


def counterpart(scenario) -> str:
    """Return the mode the report compares the recorded loop with."""
    return 'estimated' if scenario.correction.mode == 'none' else 'none'


def loops(history, scenario, progress=True) -> dict:
    """{mode: (history, scenario)} of the recorded loop and its counterpart (core loop)."""
    other = counterpart(scenario)
    if progress:
        print(f'report: running the {other} loop for the comparison '
              f'({scenario.run_duration_s:.1f} s simulated)', file=sys.stderr, flush=True)
    other_scenario = replace(scenario, correction=replace(scenario.correction, mode=other),
                             duration_s=float(history.t_s[-1]))
    return {scenario.correction.mode: (history, scenario),
            other: (simulate(other_scenario), other_scenario)}


def offsets(history, scenario) -> np.ndarray:
    """q_m,ref - q_ref (n, 2) of a corrected run, replayed from its recorded forces."""
    model = RobotModel(scenario.robot)
    correction = PathCorrection(scenario.correction, model, scenario.path)
    dt_s = scenario.control_period_s
    out = np.zeros((len(history), 2))
    if not correction.active:
        return out
    for k, t_s in enumerate(history.t_s.tolist()):
        source = correction_source(scenario.correction.mode, tuple(history.est_force[k]),
                                   tuple(history.force[k]))
        q_mref, _, q_ref, _ = correction.references(t_s, source, dt_s)
        out[k] = (q_mref[0] - q_ref[0], q_mref[1] - q_ref[1])
    return out


def comparison_rows(runs: dict, windows: dict) -> list:
    """Markdown rows: each loop's tool error max and RMS over the entry and the steady cut."""
    rows = ['| loop | entry along max / rms (m) | entry across max / rms (m) | '
            'steady along max / rms (m) | steady across max / rms (m) |',
            '|---|---|---|---|---|']
    for mode, (history, scenario) in runs.items():
        along, across = tool_errors(RobotModel(scenario.plant_robot), history.state[:, :2],
                                    scenario.path, history.t_s)
        cells = []
        for name in ('entry', 'steady_cut'):
            m = (history.t_s >= windows[name][0]) & (history.t_s <= windows[name][1])
            for e in (along, across):
                cells.append(f'{np.abs(e[m]).max():.1e} / {np.sqrt(np.mean(e[m] ** 2)):.1e}')
        rows.append(f'| {LABELS[mode]} | ' + ' | '.join(cells) + ' |')
    return rows


def write_figures(runs: dict, windows: dict, out_dir) -> list:
    """Write the three figures of :data:`FIGURES` into ``out_dir``; return their paths."""
    paths = []
    colours = {'none': 'tab:red', 'estimated': 'tab:blue', 'truth': 'tab:green'}

    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for mode, (history, scenario) in runs.items():
        along, across = tool_errors(RobotModel(scenario.plant_robot), history.state[:, :2],
                                    scenario.path, history.t_s)
        for ax, err in zip(axes, (along, across)):
            ax.plot(history.t_s, err * 1e6, color=colours[mode], lw=0.8, label=LABELS[mode])
    for ax, name in zip(axes, ('along the path (feed)', 'across the path')):
        for window, shade in (('entry', '0.85'), ('steady_cut', '0.94')):
            if window in windows:
                ax.axvspan(*windows[window], color=shade, lw=0, zorder=0)
        ax.set_yscale('symlog', linthresh=1.0)
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_ylabel(f'tool error {name}, um')
        ax.grid(True, which='both', alpha=0.3)
    axes[1].axhline(1.0, color='k', ls=':', lw=0.8)
    axes[1].axhline(-1.0, color='k', ls=':', lw=0.8, label="paper's 1 um across")
    axes[0].axhline(100.0, color='k', ls='--', lw=0.8, label="paper's 1e-4 m along")
    axes[0].axhline(-100.0, color='k', ls='--', lw=0.8)
    axes[1].set_xlabel('time, s (shaded: entry, steady cut)')
    for ax in axes:
        ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle("Tool tracking error: the paper's loop and the observer-corrected loop")
    paths.append(_save(fig, out_dir, 'correction_tool_error.png'))

    fig, ax = plt.subplots(figsize=(8, 6))
    t0, t1 = windows['entry']
    for mode, (history, scenario) in runs.items():
        model = RobotModel(scenario.plant_robot)    # the true tool: the plant's robot
        m = (history.t_s >= t0 - 0.05) & (history.t_s <= t1 + 0.05)
        tool = forward_kinematics_array(model, history.state[m, :2])
        ax.plot(tool[:, 0] * 1e3, tool[:, 1] * 1e3, color=colours[mode], lw=1.2,
                label=f'real: {LABELS[mode]}')
    ref = np.array([scenario.path.tool_reference(float(t))[0]
                    for t in np.linspace(t0 - 0.05, t1 + 0.05, 200)])
    ax.plot(ref[:, 0] * 1e3, ref[:, 1] * 1e3, 'k--', lw=1.0, label='desired')
    ax.set_xlabel('x, mm (across the feed: the stock is at +x)'
                  if scenario.process_model == 'milling' else 'x, mm (across the feed)')
    ax.set_ylabel('y, mm (feed direction)')
    ax.ticklabel_format(useOffset=False)
    # a weld's sub-millimetre span gives long, close absolute ticks: slant them apart
    ax.tick_params(axis='x', labelrotation=30)
    ax.set_title(f'Tool path at the entry, {t0 - 0.05:.3f}-{t1 + 0.05:.3f} s '
                 '(x exaggerated by the scale)')
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(True, alpha=0.3)
    paths.append(_save(fig, out_dir, 'correction_entry_path.png'))

    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for mode, (history, scenario) in runs.items():
        if mode == 'none':
            continue
        off = offsets(history, scenario)
        for axis, ax in enumerate(axes):
            ax.plot(history.t_s, off[:, axis] * 1e6, color=colours[mode], lw=0.8,
                    label=LABELS[mode])
    for axis, ax in enumerate(axes):
        ax.set_ylabel(f'joint {axis + 1}: q_m,ref - q_ref, urad')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
        for window, shade in (('entry', '0.85'), ('steady_cut', '0.94')):
            if window in windows:
                ax.axvspan(*windows[window], color=shade, lw=0, zorder=0)
    axes[1].set_xlabel('time, s')
    fig.suptitle('The correction: motor reference offset K^-1 (D qdd + H + f_q qd + J^T F_f)')
    paths.append(_save(fig, out_dir, 'correction_offset.png'))
    return paths


def _save(fig, out_dir, name):
    fig.tight_layout()
    path = out_dir / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
