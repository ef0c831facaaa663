"""
``flexjoint report``: the figures of a recorded run and a short summary against the paper.

Writes every figure of :data:`~flexjoint_ros.tools.plots.FIGURES` and
``summary.md`` (the paper table of the bag, each figure the paper states beside
ours) into the output directory, default ``<BAG>/report/``.
"""

from pathlib import Path
import sys
import time

import yaml

from ..bag import reader
from ..core import metrics
from . import correction_report
from .analysis import (
    case_estimates,
    CASES,
    changes_lines,
    format_table,
    PAPER,
    paper_levels,
    paper_table,
    plant_differs_line,
    REPLAY_KEY,
    tuning_label,
)
from .bagdata import history_of, scenario_of
from .param_changes import parameter_changes
from .plots import FIGURES, FSW_FIGURES, write_figures


def summary_markdown(table: dict, bag) -> str:
    """Markdown summary: run, windows, the metrics table against the paper's figures."""
    lines = [f'# Run report: {Path(bag).name}', '',
             f"Scenario `{table['scenario']}`, closed loop with `{table['closed_loop_case']}` "
             'measurements. Per-axis values are axis 1 / axis 2.', '']
    if 'steady_force_n' in table:
        f = table['steady_force_n']
        if 'weld' in table['windows']:
            lines += [f"Weld force (mean over the weld window): F_x = {f['x']:.2f} N, "
                      f"F_y = {f['y']:.2f} N (model: `docs/fsw_model.md`).", '']
        else:
            lines += [f"Steady-cut force: F_x = {f['x']:.2f} N, F_y = {f['y']:.2f} N "
                      f"(paper: F_y about {PAPER['steady_force_y_n']:.0f} N).", '']
    if table.get('plant_differs'):
        # the plant integrated a true robot apart from the model (--true-robot)
        lines += [f'**{plant_differs_line(table).capitalize()}** (model -> plant; the '
                  'controller, the correction and the observer used the model).', '']
    if table.get('parameter_changes'):
        lines += ['**Retuned run.** ' + changes_lines(table)[0].capitalize(), '']
        lines += [f'- {line.strip()}' for line in changes_lines(table)[1:]] + ['']
    lines += ['| case | source | tuning | window | q err max (rad) | qd err max (rad/s) | '
              'F err max (N) | F err RMS (N) | paper (q, qd, F) |',
              '|---|---|---|---|---|---|---|---|---|']
    process = table.get('process_model', 'milling')   # a weld has no paper figure
    for case, per_window in table['cases'].items():
        tuning = tuning_label(table['tunings'][case])
        paper = paper_levels(case, process)
        ref = (f"{paper['q_err_rad']:.0e} rad, {paper['qd_err_rad_s']:.0e} rad/s, "
               f"{paper['force_err_n']:.0f} N" if paper else
               'none (weld)' if process == 'fsw' else 'no claim')
        for name, row in per_window.items():
            q = ' / '.join(f'{v:.2e}' for v in row['q_err_max_rad'])
            qd = ' / '.join(f'{v:.2e}' for v in row['qd_err_max_rad_s'])
            lines.append(f"| {case} | {table['sources'][case]} | {tuning} | {name} | {q} | {qd} | "
                         f"{row['force_err_max_n']:.3g} | {row['force_err_rms_n']:.3g} | {ref} |")
    first = next(iter(table['cases'].values()))
    lines += ['', '| window | joint tracking max (rad) | tool along max (m) | '
              'tool across max (m) | paper |', '|---|---|---|---|---|']
    for name, row in first.items():
        joint = ' / '.join(f'{v:.2e}' for v in row['q_track_err_max_rad'])
        lines.append(f"| {name} | {joint} | {row['tool_err_along_max_m']:.2e} | "
                     f"{row['tool_err_across_max_m']:.2e} | "
                     f"{'none (weld)' if process == 'fsw' else '1e-4 along, 1e-6 across'} |")
    lines += ['', 'Why figures differ from the paper: `docs/results.md`.', '', '## Figures', '']
    figures = {**FIGURES, **FSW_FIGURES} if 'weld' in table['windows'] else FIGURES
    lines += [f'- [{name}]({name}): {text}' for name, text in figures.items()]
    lines += ['', '```', format_table(table), '```', '']
    return '\n'.join(lines)


def replay_document(bag):
    """Return the ``flexjoint_ros.replay`` document of a bag written by replay --out, or None."""
    text = reader.custom_data(bag).get(REPLAY_KEY)
    return yaml.safe_load(text) if text else None


def write_report(bag, out_dir=None) -> dict:
    """Write the figures and summary.md; return {'table': .., 'figures': [...], 'summary': ..}."""
    out_dir = Path(out_dir) if out_dir else Path(bag) / 'report'
    started = time.monotonic()

    def say(what):
        print(f'report: {what} ({time.monotonic() - started:.1f} s)', file=sys.stderr,
              flush=True)

    say(f'reading {bag}')
    history = history_of(bag)
    scenario = scenario_of(bag)
    changes = parameter_changes(bag)
    replayed = replay_document(bag)
    estimates = {}
    for case in CASES:
        say(f'recorded estimates of {case}' if case == scenario.encoder_case
            else f'observer pass of {case} over {len(history)} samples')
        estimates[case] = case_estimates(history, scenario, case, changes)
    say('paper table')
    table = paper_table(history, scenario, changes=changes, replayed=replayed,
                        estimates=estimates)
    labels = {case: tuning_label(t) for case, t in table['tunings'].items()}
    figures = write_figures(history, scenario, estimates, table['windows'], out_dir,
                            tunings=labels, progress=lambda name: say(f'figure {name}'))
    text = summary_markdown(table, bag)
    loop_windows = table['windows']
    if 'weld' in loop_windows:
        # a weld's traverse as the correction figures' entry (its speed ramp) and steady part
        t0, t1 = loop_windows['weld']
        start_end = min(t0 + scenario.path.ramp_s + metrics.ENTRY_SETTLE_S, t1)
        loop_windows = {'entry': [t0, start_end], 'steady_cut': [start_end, t1]}
    if 'entry' in loop_windows:
        # the recorded loop beside its counterpart (corrected or the paper's) from the core
        runs = correction_report.loops(history, scenario)
        say('figures ' + ', '.join(correction_report.FIGURES))
        figures += correction_report.write_figures(runs, loop_windows, out_dir)
        text += '\n'.join(['', '## Tool-path correction', '',
                           f'This run: {correction_report.LABELS[scenario.correction.mode]}; '
                           'beside it the other loop through the core (equal to the graph).',
                           ''] + correction_report.comparison_rows(runs, loop_windows)
                          + [''] + [f'- [{name}]({name}): {what}' for name, what
                                    in correction_report.FIGURES.items()] + [''])
    summary = out_dir / 'summary.md'
    summary.write_text(text, encoding='utf-8')
    say(f'wrote {summary}')
    return {'table': table, 'figures': [str(p) for p in figures], 'summary': str(summary),
            'end_s': float(history.t_s[-1])}
