"""
Robustness to model error (issue 10): observer errors when its robot model is wrong.

The paper's full milling pass through the in-process core loop (equal to the
graph's bag bit for bit), or a recorded bag (``--bag``); then observer passes
over its truth with the observer's robot off by -20 .. +20 % in one parameter
group at a time (core/model_error.py), for exact measurements, the quantized
position with measured speed, and the encoder-only case (speed by differences),
and every method of ``--methods``. Each method runs with the tuning
bench/estimator_table.py gives it for the case's sensors: hgo a = 2000; the
Kalman filters config/observer.yaml's default (position only) on the encoder,
``kalman+speed`` (the measured speed as a second output, docs/estimators.md)
where a speed is measured. Metrics over the steady cut: q error max and RMS per
axis, force error max and RMS.

Writes ``model_error.md`` (the table of docs/results.md), ``model_error.json``
and ``model_error.png`` into ``--out`` (default bags/model_error/), prints the
tables (one per case), then the last line ``model_error_force_rms_worst: value N``
(the worst steady RMS force error over every group and method of the measured-speed
quantized case, else of the first case). A pass costs about 1.5 s (hgo), 2.5 s
(kalman), 25-70 s (ekf) per model: ``all`` (with the ekf) takes 40-70 min,
``hgo,kalman`` about 5 min; ``--cases`` and ``--groups`` take a subset.

    .venv/bin/python bench/model_error.py [--methods hgo[,NAME..]|all] [--bag BAG]
                                          [--duration S] [--cases C,..] [--groups G,..]
                                          [--out DIR]
"""

import argparse
from dataclasses import fields, replace
import json
from pathlib import Path
import sys
import time

from estimator_table import ESTIMATORS
import numpy as np

from flexjoint_ros.core import metrics, model_error, observer
from flexjoint_ros.core.kalman import KALMAN_METHODS
from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.simulation import measure, observe_measurements, simulate
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of
from flexjoint_ros.tools.model_error_plot import plot_model_error

ERRORS = (-0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2)
CASES = ('exact', 'quantized_exact_speed', 'quantized_fd_speed')
# the cases whose motor speed is measured, not differenced: a Kalman filter takes it as an output
MEASURED_SPEED = ('exact', 'quantized_exact_speed')
# the encoder-only hgo diverges (2.6e4 N nominal, docs/results.md): above this, "diverged"
DIVERGED_N = 1e3
WINDOW = 'steady_cut'
# The observer's methods: the core's registry once there is one (issue 10's second
# estimator adds ``observer.method``), else the paper's observer alone.
REGISTRY = tuple(getattr(observer, 'METHODS', ('hgo',)))


def observer_params(base: ObserverParams, method: str) -> ObserverParams:
    """Return ``base`` with ``method``; only 'hgo' where ObserverParams has no method field."""
    if 'method' not in {f.name for f in fields(ObserverParams)}:
        if method != 'hgo':
            raise ValueError(f"--methods: {method!r}: this tree has only the paper's "
                             'observer (no observer.method)')
        return base
    return replace(base, method=method).validate()


def case_params(base: ObserverParams, method: str, case: str) -> tuple:
    """Return (label, params) of ``method`` on ``case``: bench/estimator_table.py's tuning."""
    params = observer_params(base, method)
    if method in KALMAN_METHODS and case in MEASURED_SPEED:
        speed = {k: v for k, v in ESTIMATORS['kalman+speed'].items() if k != 'method'}
        return f'{method}+speed', replace(params, **speed).validate()
    return method, params


def history_and_scenario(bag, duration_s):
    """Return the run to measure: a recorded bag, or the paper's scenario through the core loop."""
    if bag:
        from flexjoint_ros.tools.bagdata import history_of, scenario_of
        return history_of(bag, with_estimates=False), scenario_of(bag)
    scenario = load_scenario(overrides={'duration_s': duration_s} if duration_s else None)
    return simulate(scenario), scenario


def models_of(groups=tuple(model_error.GROUPS)) -> list:
    """Return the nominal model, then each group at each nonzero error: (group or None, e)."""
    return [(None, 0.0)] + [(g, e) for g in groups for e in ERRORS if e != 0.0]


def measure_all(history, scenario, methods, cases=CASES, groups=tuple(model_error.GROUPS)) -> list:
    """Return the records: one per method, case, group and error (the nominal once)."""
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    window = windows_of(scenario, history.t_s)[WINDOW]
    x = history.state
    models = models_of(groups)
    records = []
    nominal = {}
    for method in methods:
        for case in cases:
            label, params = case_params(scenario.observer, method, case)
            q_meas, qd_meas = measure(history, scenario, case)
            started = time.monotonic()
            for group, e in models:
                robot = model_error.assumed_robot(scenario.observer_robot,
                                                  {group: e} if group else {})
                q_hat, qd_hat, f_hat = observe_measurements(q_meas, qd_meas, history.gamma_m,
                                                            params, robot, dt_s)
                if group is None:
                    _check_distinct(nominal, case, method, f_hat)
                row = metrics.window_metrics(history.t_s, x[:, :2], x[:, 2:4], history.force,
                                             q_hat, qd_hat, f_hat, window)
                records.append({'method': method, 'tuning': label, 'case': case,
                                'group': group, 'error': e, 'line': f'{label}, {case}',
                                'row': row})
            print(f'  {label:12s} {case:22s} {len(models)} models '
                  f'{time.monotonic() - started:5.1f} s', file=sys.stderr, flush=True)
    return records


def _check_distinct(nominal: dict, case: str, method: str, f_hat: np.ndarray) -> None:
    """Refuse a method whose estimates are another's bit for bit: it was not run."""
    for other, seen in nominal.items():
        if other[0] == case and np.array_equal(seen, f_hat):
            raise RuntimeError(f'{method} on {case} gives the estimates of {other[1]}: '
                               'the method was not dispatched')
    nominal[(case, method)] = f_hat


def _cells(row: dict) -> list:
    """Return the cells of one method in one row: q err max, RMS per axis; F err max / RMS."""
    if row['force_err_max_n'] > DIVERGED_N:
        return [f"n/a: diverged (F err max {row['force_err_max_n']:.2g} N)", '', '']
    return [' / '.join(f'{v:.1e}' for v in row['q_err_max_rad']),
            ' / '.join(f'{v:.1e}' for v in row['q_err_rms_rad']),
            f"{row['force_err_max_n']:.3g} / {row['force_err_rms_n']:.3g}"]


def markdown(records: list) -> str:
    """Return one table per case: a row per group and error, per method q and F max / RMS."""
    index = {(r['method'], r['case'], r['group'], r['error']): r for r in records}
    methods = list(dict.fromkeys(r['method'] for r in records))
    cases = list(dict.fromkeys(r['case'] for r in records))
    keys = models_of(list(dict.fromkeys(r['group'] for r in records if r['group'])))
    tables = []
    for case in cases:
        labels = [index[(m, case, None, 0.0)]['tuning'] for m in methods]
        head = f'| {case}: group | error | ' + ' | '.join(
            f'{label}: q err max (rad) | q err RMS (rad) | F err max / RMS (N)'
            for label in labels) + ' |'
        lines = [head, '|' + '---|' * (2 + 3 * len(methods))]
        for group, e in keys:
            cells = []
            for method in methods:
                cells += _cells(index[(method, case, group, e)]['row'])
            name = group or 'none (nominal)'
            lines.append(f'| {name} | {100 * e:+.0f} % | ' + ' | '.join(cells) + ' |')
        tables.append('\n'.join(lines))
    return '\n\n'.join(tables)


def plot_rows(records: list) -> tuple:
    """
    Return (records case by case, the methods side by side; the lines left out).

    A line whose nominal model diverges (hgo on the encoder alone) would only squash
    the others' scale: it is named in the title instead.
    """
    diverged = [r['line'] for r in records
                if r['group'] is None and r['row']['force_err_max_n'] > DIVERGED_N]
    cases = list(dict.fromkeys(r['case'] for r in records))
    shown = sorted((r for r in records if r['line'] not in diverged),
                   key=lambda r: cases.index(r['case']))      # stable: methods keep order
    return shown, diverged


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--methods', default='hgo',
                        help=f"comma-separated observer methods, or 'all' ({', '.join(REGISTRY)})")
    parser.add_argument('--bag', default=None, help='a recorded bag instead of the core loop')
    parser.add_argument('--duration', type=float, default=None, help='simulated seconds')
    parser.add_argument('--cases', default=','.join(CASES), help='comma-separated cases')
    parser.add_argument('--groups', default=','.join(model_error.GROUPS),
                        help='comma-separated model error groups')
    parser.add_argument('--out', type=Path, default=Path('bags/model_error'),
                        help='directory for model_error.md, .json, .png')
    args = parser.parse_args(argv)
    methods = list(REGISTRY) if args.methods == 'all' else args.methods.split(',')
    cases, groups = args.cases.split(','), args.groups.split(',')
    try:
        for method in methods:
            observer_params(ObserverParams(), method)
        for case in cases:
            if case not in CASES:
                raise ValueError(f"--cases: unknown case {case!r} (known: {', '.join(CASES)})")
        model_error.validate({group: 0.0 for group in groups})
    except (ValueError, TypeError) as error:
        print(f'model_error: {error}', file=sys.stderr)
        return 2
    started = time.monotonic()
    history, scenario = history_and_scenario(args.bag, args.duration)
    print(f'  run: {len(history)} samples {time.monotonic() - started:5.1f} s',
          file=sys.stderr, flush=True)
    records = measure_all(history, scenario, methods, cases, groups)
    table = markdown(records)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'model_error.md').write_text(table + '\n', encoding='utf-8')
    with open(args.out / 'model_error.json', 'w', encoding='utf-8') as stream:
        json.dump({'window': windows_of(scenario, history.t_s)[WINDOW], 'records': records},
                  stream, indent=1)
    shown, diverged = plot_rows(records)
    plot_model_error(shown, args.out / 'model_error.png',
                     f'observer errors over the steady cut against the model error, '
                     f'{scenario.name}' + (f" (diverged, not drawn: {'; '.join(diverged)})"
                                           if diverged else ''))
    print(table)
    names = ('model_error.md', 'model_error.json', 'model_error.png')
    print(f"wrote {', '.join(str(args.out / n) for n in names)}", file=sys.stderr)
    worst_case = 'quantized_exact_speed' if 'quantized_exact_speed' in cases else cases[0]
    worst = max(r['row']['force_err_rms_n'] for r in records if r['case'] == worst_case)
    print(f'model_error_force_rms_worst: {worst:.3g} N')
    return 0


if __name__ == '__main__':
    sys.exit(main())
