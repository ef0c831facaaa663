"""
Results of a run against the paper's stated figures (the paper table).

Input is a :class:`~flexjoint_ros.core.simulation.History` (from the in-process
loop or read back from a bag); the case that ran is measured from its recorded
estimates, the other cases by observer passes over the same truth.
"""

import math

import numpy as np

from ..core import bounds, metrics, model_error
from ..core.fsw import FswModel
from ..core.milling import MillingModel
from ..core.robot import forward_kinematics_array, RobotModel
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


# A verdict is a measured figure against a stated bound (docs/results.md, Verdicts): the
# paper's level (it states orders of magnitude, read off log plots: a figure within
# PAPER_FACTOR of it meets it), or a bound derived for the run (core/bounds.py). Above
# DIVERGED_*, or not finite, the loop or the estimate has left the physics: 'diverged',
# unless a derived bound predicts the figure (a bounded estimator fed noise it amplifies).
PAPER_FACTOR = 3.0
DIVERGED_TOOL_M = 1e-3
DIVERGED_FORCE_N = 1e3
# the figures of an observer row and of a tracking row, with the paper's key and a short name
OBSERVER_FIGURES = (('q_err_max_rad', 'q_err_rad', 'q err', 'rad'),
                    ('qd_err_max_rad_s', 'qd_err_rad_s', 'qd err', 'rad/s'),
                    ('force_err_max_n', 'force_err_n', 'F err', 'N'))
TRACKING_FIGURES = (('tool_err_along_max_m', 'tool_err_along', 'tool along', 'm'),
                    ('tool_err_across_max_m', 'tool_err_across', 'tool across', 'm'))
VERDICT_STATUSES = ('within_paper', 'within_bound', 'worse', 'unjudged', 'diverged')


def paper_levels(case: str, process_model: str = 'milling'):
    """
    Return the paper's levels of ``case`` ({q_err_rad, ..}), None if it states none here.

    None for a weld (``process_model`` fsw): the paper's levels are of its milling run.
    """
    return None if process_model == 'fsw' else PAPER.get(case)


def _values(value) -> list:
    return [float(v) for v in value] if isinstance(value, (list, tuple)) else [float(value)]


def judge(row: dict, figures: tuple, paper: dict = None, bound: dict = None,
          diverged_at: dict = None) -> dict:
    """
    Return the verdict of one row: {"status", "verdict"} (:data:`VERDICT_STATUSES`).

    ``figures``: :data:`OBSERVER_FIGURES` or :data:`TRACKING_FIGURES`; ``paper``: the
    paper's levels (None: it states none); ``bound``: the derived bounds, keyed as the
    row (per axis where the row is), None if none applies; ``diverged_at``: {row key:
    level} above which the figure is a divergence unless ``bound`` predicts it. Each
    figure meets the paper (within :data:`PAPER_FACTOR`), else its bound, else is worse;
    the row takes its worst figure's verdict.
    """
    statuses, over_paper, over_bound = set(), [], []
    for key, paper_key, name, unit in figures:
        values = _values(row[key])
        limits = _values(bound[key]) if bound and key in bound else None
        if limits is not None and len(limits) != len(values):
            limits = limits * len(values)
        level = paper.get(paper_key) if paper else None
        for i, value in enumerate(values):
            if not math.isfinite(value):
                return {'status': 'diverged', 'verdict': f'diverged ({name} not finite)'}
            covered = limits is not None and value <= limits[i]
            top = (diverged_at or {}).get(key)
            if top is not None and value > top and not covered:
                return {'status': 'diverged',
                        'verdict': f'diverged ({name} {value:.2g} {unit} > {top:g} {unit})'}
            if level is not None and value <= PAPER_FACTOR * level:
                statuses.add('within_paper')
            elif covered:
                statuses.add('within_bound')
            elif level is None and limits is None:
                statuses.add('unjudged')
            else:
                statuses.add('worse')
                if level is not None:
                    over_paper.append(value / level)
                if limits is not None:
                    # a bound of zero (the derivation predicts no error) exceeded: x inf
                    over_bound.append(value / limits[i] if limits[i] > 0.0 else math.inf)
    if 'worse' in statuses:
        parts = ([f'the paper (x {max(over_paper):.2g})'] if over_paper else []) + \
            ([f'the derived bound (x {max(over_bound):.2g})'] if over_bound else [])
        return {'status': 'worse', 'verdict': 'worse than ' + ' and '.join(parts)}
    if 'unjudged' in statuses:
        return {'status': 'unjudged', 'verdict': 'unjudged: no paper figure, no derived bound'}
    if 'within_bound' in statuses:
        return {'status': 'within_bound', 'verdict': 'within the derived bound'}
    return {'status': 'within_paper', 'verdict': 'within the paper'}


def observer_verdict(case: str, row: dict, process_model: str = 'milling',
                     bound: dict = None) -> dict:
    """Return :func:`judge` of one observer row: the paper's level of its case, its bound."""
    return judge(row, OBSERVER_FIGURES, paper_levels(case, process_model), bound,
                 {'force_err_max_n': DIVERGED_FORCE_N})


def tracking_verdict(row: dict, process_model: str = 'milling', bound: dict = None) -> dict:
    """Return :func:`judge` of one tracking row: 1e-4 along, 1e-6 across (milling), its bound."""
    paper = PAPER if process_model != 'fsw' else None
    # the tool leaving the path by over 1 mm is a divergence whatever a bound says
    for key, _, name, unit in TRACKING_FIGURES:
        if row[key] > DIVERGED_TOOL_M:
            return {'status': 'diverged',
                    'verdict': f'diverged ({name} {row[key]:.2g} {unit} > {DIVERGED_TOOL_M:g} m)'}
    return judge(row, TRACKING_FIGURES, paper, bound)


def _row_params(scenario: Scenario, tuning: dict):
    """Return the ObserverParams a row ran with: the scenario's, the row's method and gains."""
    from dataclasses import replace
    params = scenario.observer
    method = tuning.get('observer.method', params.method)
    changes = {'method': method}
    for key in ('observer.a', 'observer.G'):
        if tuning.get(key) is not None:
            changes[key.split('.', 1)[1]] = float(tuning[key])
    return replace(params, **changes)


def _link_quantum(scenario: Scenario, case: str) -> list:
    """Return h / N per axis of ``case`` (zeros where the positions are exact)."""
    quantized, _ = ENCODER_CASES[case]
    return [2.0 * math.pi / scenario.counts_per_rev / n * quantized
            for n in scenario.robot.gear_ratios]


def verdicts(history: History, scenario: Scenario, table: dict, estimates: dict,
             replayed: dict = None) -> dict:
    """
    Return {"verdicts": {CASE: {WINDOW: ..}}, "tracking_verdicts": {WINDOW: ..}, "diverged"}.

    Each verdict is :func:`judge`'s with ``"paper"`` and ``"bound"`` (the derived bounds of
    core/bounds.py for the run: observer rows of hgo, every tracking row; None where none
    applies). ``diverged``: one line per diverged row, the case and the window named.
    """
    model = RobotModel(scenario.robot)
    dt_s = scenario.control_period_s
    process = scenario.process_model
    t_s = history.t_s
    out = {'verdicts': {}, 'tracking_verdicts': {}, 'diverged': []}
    inputs = bounds.observer_bound_inputs(model, history) if len(history) > 1 else None
    for case, per_window in table['cases'].items():
        params = _row_params(scenario, table['tunings'][case])
        speed_differenced = ENCODER_CASES[case][1] == 'finite_difference'
        out['verdicts'][case] = {}
        for name, row in per_window.items():
            bound = None if inputs is None else bounds.observer_bounds(
                model, params, inputs, t_s, table['windows'][name],
                _link_quantum(scenario, case), speed_differenced, dt_s)
            verdict = observer_verdict(case, row, process, bound)
            verdict.update(paper=paper_levels(case, process), bound=bound)
            out['verdicts'][case][name] = verdict
            if verdict['status'] == 'diverged':
                out['diverged'].append(f"case {case} [{table['sources'][case]}], window "
                                       f"{name}: {verdict['verdict']}")
    loop_case = scenario.encoder_case
    # a replay --out bag's estimates are the replay's, not those the loop was corrected by
    loop_estimate = None if replayed else (estimates or {}).get(loop_case, (None,) * 3)[2]
    prediction = None
    if len(history) > 1 and not scenario.excitation.enabled and (
            scenario.correction.mode != 'estimated' or loop_estimate is not None):
        prediction = bounds.tool_error_prediction(model, scenario, history,
                                                  _link_quantum(scenario, loop_case),
                                                  loop_estimate)
    first = next(iter(table['cases'].values()), {})
    if scenario.excitation.enabled:
        # the excitation moves the tool on purpose: no figure of the paper or bound to hold
        for name in first:
            out['tracking_verdicts'][name] = {
                'status': 'unjudged', 'paper': None, 'bound': None,
                'verdict': 'unjudged: an identification run (the excitation moves the tool)'}
        first = {}
    for name, row in first.items():
        bound = None if prediction is None else {
            key: bounds.window_max(t_s, values, table['windows'][name])
            for key, values in zip(('tool_err_along_max_m', 'tool_err_across_max_m'),
                                   prediction)}
        verdict = tracking_verdict(row, process, bound)
        verdict.update(paper={k: PAPER[k] for k in ('tool_err_along', 'tool_err_across')}
                       if process != 'fsw' else None, bound=bound)
        out['tracking_verdicts'][name] = verdict
        if verdict['status'] == 'diverged':
            out['diverged'].append(f'tracking (closed loop, case {loop_case}), window {name}: '
                                   f"{verdict['verdict']}")
    # the loop's own rows first: the one line a command prints names the first
    out['diverged'].sort(key=lambda line: 0 if '[recorded]' in line else
                         1 if line.startswith('tracking') else 2)
    return out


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
    # an identification run holds poses, not the tool line: its tool's reference is where
    # its link reference puts the tool (in the model's kinematics, as the controller has it)
    reference_xy = (forward_kinematics_array(RobotModel(scenario.robot), history.q_ref)
                    if scenario.excitation.enabled else None)
    along, across = metrics.tool_errors(model, x[:, :2], scenario.path, t_s, reference_xy)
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
    used = {}
    for case in cases:
        q_hat, qd_hat, f_hat = (estimates or {}).get(case) or \
            case_estimates(history, scenario, case, changes)
        out['sources'][case] = ('replay' if replayed else 'recorded') \
            if case == scenario.encoder_case else 'observer pass'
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
        used[case] = (q_hat, qd_hat, f_hat)
    out.update(verdicts(history, scenario, out, used, replayed))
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


def origin_line(table: dict) -> str:
    """
    Say in one line which rows are the recorded loop's, which a replay's, which passes.

    A bag written by ``replay --out`` mixes them: its closed-loop case's estimates are the
    replayed estimator's (source ``replay``), the tracking and the truth the loop's.
    """
    loop = table['closed_loop_case']
    passes = [case for case, source in table['sources'].items() if source == 'observer pass']
    rest = f"; {', '.join(passes)}: observer passes over the recorded truth" if passes else ''
    if table['sources'].get(loop) == 'replay':
        return ("origins: the tracking and the true force are the recorded loop's; the "
                f"{loop} rows are the replayed estimator's (replay --out), which the loop "
                f'never ran on{rest}')
    return f"origins: the tracking and the {loop} rows are the recorded loop's{rest}"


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
    lines.append(origin_line(table))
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
             f"{'paper (q, qd, F)':19s} {'derived bound (q, qd, F)':25s} verdict"
    lines += ['', header, '-' * len(header)]
    stored = table.get('verdicts') or {}     # paper_table's, with the run's derived bounds
    for case, per_window in table['cases'].items():
        paper = paper_levels(case, process)
        ref = (f"{paper['q_err_rad']:.0e}, {paper['qd_err_rad_s']:.0e}, "
               f"{paper['force_err_n']:.0f}" if paper else
               'no claim' if process != 'fsw' else 'none (weld)')
        for name, row in per_window.items():
            label = f"{case} [{table['sources'][case]}] {name}"
            verdict = stored.get(case, {}).get(name) or observer_verdict(case, row, process)
            lines.append(f"{label:{width}s} {tuning_labels[case]:{tw}s} "
                         f"{_fmt(row['q_err_max_rad']):>19s} "
                         f"{_fmt(row['qd_err_max_rad_s']):>19s} "
                         f"{row['force_err_max_n']:11.3g} {row['force_err_rms_n']:11.3g}  "
                         f"{ref:19s} {_bound_text(verdict.get('bound'), OBSERVER_FIGURES):25s} "
                         f"{verdict['verdict']}")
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
    tracking = table.get('tracking_verdicts') or {}
    for name, row in first.items():
        verdict = tracking.get(name) or tracking_verdict(row, process)
        lines.append(
            f"  {name:{names}s} joint {_fmt(row['q_track_err_max_rad'])} rad   tool along "
            f"{row['tool_err_along_max_m']:.2e} m (rms {row['tool_err_along_rms_m']:.1e})  "
            f"across {row['tool_err_across_max_m']:.2e} m (rms {row['tool_err_across_rms_m']:.1e})"
            f"   {paper_tracking}   bound {_bound_text(verdict.get('bound'), TRACKING_FIGURES)}"
            f"   {verdict['verdict']}")
    return '\n'.join(lines)


def _bound_text(bound, figures) -> str:
    """'1e-06, 4e-03, 46' (the largest axis of each figure) or 'none'."""
    if not bound:
        return 'none'
    return ', '.join(f'{max(_values(bound[key])):.1e}' if unit != 'N'
                     else f'{bound[key]:.3g}' for key, _, _, unit in figures)
