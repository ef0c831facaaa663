"""
Results of a run against the paper's stated figures (the paper table).

Input is a :class:`~flexjoint_ros.core.simulation.History` (from the in-process
loop or read back from a bag); the case that ran is measured from its recorded
estimates, the other cases by observer passes over the same truth.
"""

import numpy as np

from ..core import metrics, model_error
from ..core.fsw import FswModel
from ..core.milling import MillingModel
from ..core.robot import RobotModel
from ..core.scenario import ENCODER_CASES, Scenario
from ..core.simulation import History, observe
from ..robot_file import describe_differences, differences
from .param_changes import describe, observer_retunes

REPLAY_KEY = 'flexjoint_ros.replay'   # custom data of a bag written by ``replay --out``

CASES = tuple(ENCODER_CASES)

# What the paper states (text of its results section and Figs. 7-17).
PAPER = {
    'steady_force_y_n': 60.0,
    'exact': {'q_err_rad': 1e-7, 'qd_err_rad_s': 1e-4, 'force_err_n': 1.0},
    'quantized_exact_speed': {'q_err_rad': 1e-5, 'qd_err_rad_s': 1e-2, 'force_err_n': 5.0},
    'tool_err_along': 1e-4,
    'tool_err_across': 1e-6,
}


# A measured figure reproduces the paper's if it is within half a decade of it (the paper
# states orders of magnitude, read off log plots); above, the verdict names the section of
# docs/results.md that explains it.
REPRODUCED_FACTOR = 10.0 ** 0.5
RESULTS_SECTIONS = {
    'exact': 'Observer errors with exact measurements',
    'quantized_exact_speed': 'Quantized measurements',
    'quantized_fd_speed': 'Quantized measurements',
    'none': 'Tracking error: the static compliance of the joints',
    'estimated': 'Tool-path correction: the estimates put the tool on the path',
    'truth': 'Tool-path correction: the estimates put the tool on the path',
    # a process model's section: the paper has milling figures only, none of a weld
    'fsw': 'Friction stir welding: one seam (issue 12)',
}


def _no_weld_figure() -> str:
    return f"no paper figure (weld): docs/results.md '{RESULTS_SECTIONS['fsw']}'"


def paper_levels(case: str, process_model: str = 'milling'):
    """
    Return the paper's levels of ``case`` ({q_err_rad, ..}), None if it states none here.

    None for a weld (``process_model`` fsw): the paper's levels are of its milling run.
    """
    return None if process_model == 'fsw' else PAPER.get(case)


def _verdict(over: list, section: str) -> str:
    if not over:
        return 'reproduced'
    return f"explained ({', '.join(over)}): docs/results.md '{section}'"


def _over(measured, paper: float, name: str) -> list:
    value = float(np.max(measured))
    return [f'{name} {value / paper:.2g}x'] if value > REPRODUCED_FACTOR * paper else []


def observer_verdict(case: str, row: dict, process_model: str = 'milling') -> str:
    """
    Return the verdict of one observer row against the paper's figure of its case.

    'reproduced' if every max error is within :data:`REPRODUCED_FACTOR` of the paper's
    level, else 'explained (F 4.4x, ..)' with the docs/results.md section that explains
    the excess; a case the paper claims nothing for says so, with its section. A weld
    (``process_model`` fsw) is not judged by the paper's milling levels: it has no
    figure in the paper, the verdict points to the FSW section.
    """
    if process_model == 'fsw':
        return _no_weld_figure()
    section = RESULTS_SECTIONS.get(case, '')
    paper = PAPER.get(case)
    if not paper:
        return f"no claim: docs/results.md '{section}'"
    over = (_over(row['q_err_max_rad'], paper['q_err_rad'], 'q')
            + _over(row['qd_err_max_rad_s'], paper['qd_err_rad_s'], 'qd')
            + _over(row['force_err_max_n'], paper['force_err_n'], 'F'))
    return _verdict(over, section)


def tracking_verdict(correction: str, row: dict, process_model: str = 'milling') -> str:
    """
    Return the verdict of one tracking row against the paper's 1e-4 along, 1e-6 across.

    A weld: no paper figure, as :func:`observer_verdict`.
    """
    if process_model == 'fsw':
        return _no_weld_figure()
    over = (_over(row['tool_err_along_max_m'], PAPER['tool_err_along'], 'along')
            + _over(row['tool_err_across_max_m'], PAPER['tool_err_across'], 'across'))
    return _verdict(over, RESULTS_SECTIONS.get(correction, RESULTS_SECTIONS['none']))


def windows_of(scenario: Scenario, t_s: np.ndarray) -> dict:
    """Cut windows of the scenario's nominal path on the time grid ``t_s``."""
    if scenario.process_model == 'fsw':
        return metrics.weld_windows(FswModel(scenario.fsw, scenario.path).phase_times(), t_s)
    if scenario.process_model != 'milling':
        return {'whole_run': [float(t_s[0]), float(t_s[-1])]}
    milling = MillingModel(scenario.milling, scenario.workpiece)
    windows = metrics.cut_windows(
        metrics.engaged_angle_along_path(milling, scenario.path, t_s), t_s)
    before = metrics.before_contact_window(windows, t_s)
    if before is not None:
        windows['before_contact'] = before
    return windows


def no_cut_message(bag, end_s: float) -> str:
    """
    Return the one line every command prints for a run without a cut.

    Not an error: the bag is a valid run, so the commands exit 0 (docs/interfaces.md).
    """
    return (f'{bag}: no cut: the path does not reach the stock in the {end_s:.4f} s '
            'recorded; no window to measure')


def case_estimates(history: History, scenario: Scenario, case: str, changes=()) -> tuple:
    """
    (est_q, est_qd, est_force) of ``case``: recorded if it is the case that ran, else a pass.

    ``changes``: the run's recorded parameter changes (tools/param_changes.py); a pass
    applies the observer's at the steps the run's observer did, so every case of the
    table has the tuning of the recorded one.
    """
    if case == scenario.encoder_case:
        return history.est_q, history.est_qd, history.est_force
    start, retunes, _ = observer_retunes(changes, scenario.observer, history.stamp_ns)
    return observe(history, scenario, case, start, retunes=retunes)


# The parameters that set each method's bandwidth, named in its tunings and labels
# (the others, bounds and noise levels, stay as the scenario has them): the gain of the
# high-gain observer, the force process noise densities of the Kalman filters. A Kalman
# row carried the a and G it never reads.
MAIN_PARAMETERS = {'hgo': {'observer.a': 'a', 'observer.G': 'G'},
                   'kalman': {'observer.kalman_force_psd_n2_s': 'S_F',
                              'observer.kalman_force_rate_psd_n2_s3': 'S_R'}}
MAIN_PARAMETERS['ekf'] = MAIN_PARAMETERS['kalman']
# set_by of a row whose tuning is the run's own: a bag's run_info, or the scenario an
# in-process paper-table simulated (with its -p overrides); the label names only others
OWN_TUNING = ('run_info', 'scenario')


def main_parameters(method: str, tuning) -> dict:
    """Return {"observer.NAME": value} of ``method``'s :data:`MAIN_PARAMETERS` in ``tuning``."""
    get = tuning.get if isinstance(tuning, dict) else \
        (lambda key: getattr(tuning, key.split('.', 1)[1]))
    return {key: get(key) for key in MAIN_PARAMETERS.get(method, MAIN_PARAMETERS['hgo'])}


def case_tunings(history: History, scenario: Scenario, cases=CASES, changes=(),
                 replayed: dict = None, set_by: str = 'run_info') -> dict:
    """
    Return {CASE: {"observer.method", its main parameters, "retunes", "set_by", "model_error"}}.

    The tuning each row used: the method and its :data:`MAIN_PARAMETERS` (``observer.a``,
    ``observer.G`` for hgo; the force noise densities for kalman and ekf), and the
    relative model errors ({group: e}) of the robot its observer assumed ({}: the
    recorded robot).

    The observer passes start from the run's tuning and apply the recorded observer
    changes (``retunes`` counts those after the first estimate); ``set_by`` names where
    that tuning came from: ``run_info`` for a bag, ``scenario`` for an in-process run.
    ``replayed``: the ``flexjoint_ros.replay`` document of a bag written by ``replay
    --out``, whose recorded estimates (the closed-loop case's rows) have the replay's
    tuning and case.
    """
    start, retunes, _ = observer_retunes(changes, scenario.observer, history.stamp_ns)
    out = {}
    for case in cases:
        if replayed and case == scenario.encoder_case:
            tuning = replayed.get('tuning') or {}
            method = tuning.get('observer.method', 'hgo')
            out[case] = {'observer.method': method, **main_parameters(method, tuning),
                         'retunes': len(replayed.get('tuning_changes') or ()),
                         'set_by': 'replay' if replayed.get('case', case) == case
                         else f"replay of {replayed['case']}",
                         'model_error': dict(replayed.get('model_error') or {})}
        else:
            out[case] = {'observer.method': start.method,
                         **main_parameters(start.method, start), 'retunes': len(retunes),
                         'set_by': set_by, 'model_error': {}}
    return out


def tuning_label(tuning: dict) -> str:
    """
    Return 'a=2000 G=1' or 'kalman S_F=1 S_R=100000' (+ 'N retunes', '(replay ..)').

    The method's main parameters (:data:`MAIN_PARAMETERS`) present in ``tuning``; a
    model error is named after them ('a=2000 G=1 model stiffness -10% (replay)'), and
    where the tuning came from unless it is the run's own (:data:`OWN_TUNING`).
    """
    method = tuning.get('observer.method') or 'hgo'
    values = ' '.join(f'{short}={tuning[key]:g}'
                      for key, short in MAIN_PARAMETERS.get(method, {}).items()
                      if tuning.get(key) is not None)
    text = values if method == 'hgo' else f'{method} {values}'.strip()
    errors = tuning.get('model_error') or {}
    if any(e != 0.0 for e in errors.values()):
        text += f' {model_error.label(errors)}'
    if tuning['retunes']:
        text += f" +{tuning['retunes']} retune{'s' if tuning['retunes'] > 1 else ''}"
    if tuning['set_by'] not in OWN_TUNING:
        text += f" ({tuning['set_by']})"
    return text


def paper_table(history: History, scenario: Scenario, cases=CASES, changes=(),
                replayed: dict = None, estimates: dict = None, set_by: str = 'run_info') -> dict:
    """
    Return the paper table as the stable JSON of docs/interfaces.md.

    ``{"steady_force_n": {"x", "y"}, "windows": {..}, "cases": {CASE: {WINDOW: {..}}},
    "sources": {CASE: "recorded" | "observer pass"}, "tunings": {CASE: {..}}}``, and
    ``"parameter_changes"`` (``changes``, see :func:`case_estimates`) when the run had
    any. ``replayed``, ``set_by`` (``scenario`` for an in-process run): see
    :func:`case_tunings`. ``estimates``: {CASE: (q, qd, F)} already computed by
    :func:`case_estimates` (the report's, not computed twice).
    """
    t_s = history.t_s
    windows = windows_of(scenario, t_s)
    # the true tool's error: the plant's robot (the model's unless a true robot is given)
    model = RobotModel(scenario.plant_robot)
    x = history.state
    along, across = metrics.tool_errors(model, x[:, :2], scenario.path, t_s)
    out = {'scenario': scenario.name, 'process_model': scenario.process_model,
           'closed_loop_case': scenario.encoder_case,
           'correction': scenario.correction.mode, 'observer_methods': observer_methods(),
           'windows': windows, 'cases': {}, 'sources': {}, 'contact_delay_s': {}}
    if changes:
        out['parameter_changes'] = list(changes)
    differs = differences(scenario.robot, scenario.plant_robot)
    if differs:
        # only then: a run on the model alone keeps today's table
        out['plant_differs'] = {name: list(pair) for name, pair in differs.items()}
    if 'steady_cut' in windows:
        out['steady_force_n'] = metrics.steady_force(t_s, history.force, windows)
    elif 'weld' in windows:
        # a weld's steady force: the mean over the weld window (traverse)
        out['steady_force_n'] = metrics.steady_force(t_s, history.force, windows, 'weld')
    out['tunings'] = case_tunings(history, scenario, cases, changes, replayed, set_by)
    for case in cases:
        q_hat, qd_hat, f_hat = (estimates or {}).get(case) or \
            case_estimates(history, scenario, case, changes)
        out['sources'][case] = 'recorded' if case == scenario.encoder_case else 'observer pass'
        per_window = {}
        for name, window in windows.items():
            row = metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force,
                                         q_hat, qd_hat, f_hat, window)
            row.update(metrics.tracking_metrics(t_s, x[:, :2], history.q_ref, along, across,
                                                window))
            per_window[name] = row
        out['cases'][case] = per_window
        if 'whole_cut' in windows:
            # a weld has no contact window: no entry rather than null, which reads 'never'
            out['contact_delay_s'][case] = metrics.contact_delay_s(
                t_s, f_hat, windows['whole_cut'][0])
    return out


def observer_methods() -> dict:
    """Return {method: [its observer.* parameters]}: the estimators observer.method offers."""
    from dataclasses import fields

    from ..core.observer import METHODS, ObserverParams
    names = [f.name for f in fields(ObserverParams) if f.name != 'method']
    kalman = [f'observer.{n}' for n in names if n.startswith('kalman_')]
    out = {}
    for method in METHODS:
        own = kalman if method != 'hgo' else \
            [f'observer.{n}' for n in names if not n.startswith('kalman_')]
        out[method] = own if method == 'hgo' else own + ['observer.substeps']
    return out


def changes_lines(table: dict) -> list:
    """Lines naming the run's runtime parameter changes (none: no line)."""
    changes = table.get('parameter_changes') or ()
    if not changes:
        return []
    return ['parameters changed during the run (run_info has the start values; the observer '
            'passes apply the observer changes at the same steps):'] + \
        [f'  {describe(c)}' for c in changes]


def _fmt(value) -> str:
    if isinstance(value, list):
        return ' / '.join(f'{v:.2e}' for v in value)
    return f'{value:.2e}'


def _delay_text(table: dict, case: str, delay_s) -> str:
    """'13.4 ms', 'never', or, if the estimate crossed the level before contact, say so."""
    before = table['cases'].get(case, {}).get('before_contact', {})
    # the true force is 0 before contact, so the window's force error is the estimate: a
    # cell controller would have seen contact already, and a delay would read as 0 ms
    if before.get('force_err_max_n', 0.0) > metrics.CONTACT_FORCE_N:
        return f"reads > {metrics.CONTACT_FORCE_N:g} N before contact " \
               f"(max {before['force_err_max_n']:.3g} N)"
    return 'never' if delay_s is None else f'{1e3 * delay_s:.1f} ms'


def plant_differs_line(table: dict) -> str:
    """Return 'plant differs from the model: key: model -> plant; ...' of a table."""
    return describe_differences(table['plant_differs'])


def format_table(table: dict) -> str:
    """Human-readable table: ours beside each figure the paper states."""
    correction = table.get('correction', 'none')
    loop = {'none': "the paper's loop (no tool-path correction)",
            'estimated': 'tool-path correction from the estimates',
            'truth': 'tool-path correction from the TRUE force (an upper bound)'}[correction]
    lines = [f"scenario {table['scenario']}, closed loop with {table['closed_loop_case']} "
             f'measurements, {loop}; per-axis values as axis1 / axis2']
    if 'steady_force_n' in table:
        f = table['steady_force_n']
        if 'weld' in table['windows']:
            lines.append(f"weld force (mean over weld)  F_x {f['x']:8.2f} N   "
                         f"F_y {f['y']:8.2f} N   (no paper figure: docs/fsw_model.md)")
        else:
            lines.append(f"steady cut force  F_x {f['x']:8.2f} N   F_y {f['y']:8.2f} N   "
                         f"(paper: F_y about {PAPER['steady_force_y_n']:.0f} N)")
    lines += changes_lines(table)
    if table.get('plant_differs'):
        lines.append(plant_differs_line(table))
    if not table['windows']:
        # a run without a cut: a header over no rows and an empty tracking list said nothing
        return '\n'.join(lines + ['no cut: no window to measure'])
    # columns as wide as the longest label ('quantized_fd_speed [observer pass]
    # before_contact' overflowed a fixed 46 and shifted its row)
    names = max([11] + [len(name) for name in table['windows']])
    labels = [f"{case} [{table['sources'][case]}] {name}"
              for case, per_window in table['cases'].items() for name in per_window]
    width = max([46] + [len(label) for label in labels])
    for name, (t0, t1) in table['windows'].items():
        lines.append(f'window {name:{names}s} {t0:7.4f} s .. {t1:7.4f} s')
    tunings = table.get('tunings', {})
    process = table.get('process_model', 'milling')
    tuning_labels = {case: tuning_label(tunings[case]) if case in tunings else '?'
                     for case in table['cases']}
    tw = max([19] + [len(label) for label in tuning_labels.values()])   # 'kalman S_F=1 S_R=100000'
    header = f"{'case [source] window':{width}s} {'tuning':{tw}s} {'q err max rad':>19s} " \
             f"{'qd err max rad/s':>19s} {'F err max N':>11s} {'F err rms N':>11s}  " \
             f"{'paper (q, qd, F)':19s} verdict"
    lines += ['', header, '-' * len(header)]
    for case, per_window in table['cases'].items():
        paper = paper_levels(case, process)
        ref = (f"{paper['q_err_rad']:.0e}, {paper['qd_err_rad_s']:.0e}, "
               f"{paper['force_err_n']:.0f}" if paper else
               'no claim' if process != 'fsw' else 'none (weld)')
        for name, row in per_window.items():
            label = f"{case} [{table['sources'][case]}] {name}"
            lines.append(f"{label:{width}s} {tuning_labels[case]:{tw}s} "
                         f"{_fmt(row['q_err_max_rad']):>19s} "
                         f"{_fmt(row['qd_err_max_rad_s']):>19s} "
                         f"{row['force_err_max_n']:11.3g} {row['force_err_rms_n']:11.3g}  "
                         f'{ref:19s} {observer_verdict(case, row, process)}')
    delays = table.get('contact_delay_s') or {}
    if delays:
        lines += ['', f'contact detection, first contact to |F_hat| > {metrics.CONTACT_FORCE_N:g} '
                  'N: ' + ', '.join(f'{case} {_delay_text(table, case, d)}'
                                    for case, d in delays.items())]
    first = next(iter(table['cases'].values()))
    lines += ['', f'tracking (closed loop, correction {correction}; identical for every '
              'observer case)']
    paper_tracking = (f"(paper: {PAPER['tool_err_along']:.0e} along, "
                      f"{PAPER['tool_err_across']:.0e} across, rad in text / m in Fig. 8)"
                      if process != 'fsw' else '(paper: milling only)')
    for name, row in first.items():
        lines.append(
            f"  {name:{names}s} joint {_fmt(row['q_track_err_max_rad'])} rad   tool along "
            f"{row['tool_err_along_max_m']:.2e} m (rms {row['tool_err_along_rms_m']:.1e})  "
            f"across {row['tool_err_across_max_m']:.2e} m (rms {row['tool_err_across_rms_m']:.1e})"
            f"   {paper_tracking}   {tracking_verdict(correction, row, process)}")
    return '\n'.join(lines)
