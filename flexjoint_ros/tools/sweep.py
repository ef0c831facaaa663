"""
``flexjoint sweep``: the paper table's observer metrics for a grid of tunings of one bag.

Every combination of the ``--grid`` values is the bag's recorded tuning with
those values changed, validated as ``flexjoint replay`` validates one tuning
(replay.canonical_name, replay.resolve_tuning). All combinations run in one
vectorised pass of :class:`~flexjoint_ros.core.observer_batch.BatchObserver`
(one pass per group of equal structural parameters, form and substeps, when
those are swept; the assumed robot model may differ by tuning), over the bag's recorded
measurements or, with ``--case``, those of another case re-derived from the
truth, exactly as replay does it: each row equals ``flexjoint replay`` with
that tuning.

``model_error.GROUP`` grids (core/model_error.py) are swept one group at a
time, the other groups nominal: a sensitivity per group, not their product
(7 values of 5 groups are 31 models, their product 16,807). The models are
columns of the same pass, like the tunings.

Outputs in ``DIR`` (default ``BAG/sweep/``): ``sweep.csv`` (one row per
tuning: its swept values, then one column per ``WINDOW.METRIC``, per-axis
metrics as ``WINDOW.METRIC.1`` / ``.2``), ``sweep.json`` (the best tuning per
column, the grid, the case) and ``sweep.png`` (errors against the gain).
"""

import csv
import itertools
import json
import math
from pathlib import Path
import time

import numpy as np
import yaml

from ..core import metrics
from ..core.observer_batch import observe_batch_metrics
from ..core.simulation import observe_measurements
from ..core.timebase import ns_to_s, period_ns
from .analysis import no_cut_message, observer_methods, windows_of
from .bagdata import history_of, scenario_of
from .replay import (
    canonical_name,
    case_measurements,
    MODEL_ERROR_PREFIX,
    recorded_tuning,
    ReplayError,
    resolve_tuning,
    yaml_number,
)

SUMMARY_METRICS = ('force_err_rms_n', 'force_err_max_n', 'q_err_max_rad', 'qd_err_max_rad_s')
GRID_FORMS = 'NAME=START:STOP:COUNT (log-spaced, inclusive) or NAME=v1,v2,...'
# Axis labels of the observer's fields (docs/interfaces.md, observer parameters).
LABELS = {
    'observer.a': 'observer gain a, rad/s',
    'observer.G': 'gain factor G (dimensionless)',
    'observer.speed_bound_rad_s': 'speed bound M_s, rad/s',
    'observer.deflection_bound_rad': 'deflection bound N_s, rad',
    'observer.force_bound_n': 'force bound F_m, N',
    'observer.jacobian_bound_m': 'Jacobian bound, m',
    'observer.substeps': 'RK4 substeps per period',
    'observer.form': 'observer form',
    'observer.method': 'estimator',
    'observer.kalman_force_psd_n2_s': 'force random walk S_F, N^2/s',
    'observer.kalman_force_rate_psd_n2_s3': 'force-rate random walk S_R, N^2/s^3',
    'observer.kalman_torque_psd_n2m2_s': 'motor torque noise S_m, N^2 m^2 s',
    'observer.kalman_position_noise_counts': 'position noise, counts RMS',
    'observer.kalman_speed_noise_rad_s': 'speed noise, rad/s RMS',
}


class NoCutError(ReplayError):
    """The bag has no cut: no window, so no metric to sweep (not an input error: exit 0)."""


def parse_grid(spec: str) -> tuple:
    """
    Parse one ``--grid`` spec to (canonical name, list of values).

    ``a=500:5000:4``: COUNT values log-spaced from START to STOP, both
    included (numpy.geomspace); ``G=1,2`` or ``form=corrected,literal``:
    the values, read as YAML (a robot pair as ``[3.67e4, 8.9e3]``). Raises
    ReplayError with a one-line message.
    """
    name, sep, text = str(spec).partition('=')
    name, text = name.strip(), text.strip()
    if not sep or not name or not text:
        raise ReplayError(f'--grid {spec!r}: expected {GRID_FORMS}')
    name = canonical_name(name)
    parts = text.split(':')
    if len(parts) == 3 and not text.startswith('['):
        values = _log_range(spec, *parts)
    elif ':' in text and not text.startswith('['):
        raise ReplayError(f'--grid {spec!r}: a range is START:STOP:COUNT (three fields)')
    else:
        try:
            values = yaml.safe_load('[' + text + ']')
        except yaml.YAMLError:
            raise ReplayError(f'--grid {spec!r}: values are not a comma-separated YAML list') \
                from None
        values = [yaml_number(v) for v in values]
        if not values or any(v is None for v in values):
            raise ReplayError(f'--grid {spec!r}: empty value')
    if name == 'observer.substeps':
        values = [int(v) if isinstance(v, float) and v.is_integer() else v for v in values]
    if len({repr(v) for v in values}) != len(values):
        raise ReplayError(f'--grid {spec!r}: repeated value')
    return name, values


def _log_range(spec, start, stop, count) -> list:
    try:
        start, stop = float(start), float(stop)
    except ValueError:
        raise ReplayError(f'--grid {spec!r}: START and STOP must be numbers') from None
    try:
        count = int(count)
    except ValueError:
        raise ReplayError(f'--grid {spec!r}: COUNT must be an integer') from None
    if not (math.isfinite(start) and math.isfinite(stop)) or start <= 0.0 or stop <= 0.0:
        raise ReplayError(f'--grid {spec!r}: a log-spaced range needs START, STOP > 0')
    if count < 2:
        raise ReplayError(f'--grid {spec!r}: COUNT must be >= 2 (one value: NAME=VALUE)')
    if start == stop:
        raise ReplayError(f'--grid {spec!r}: START equals STOP')
    return [float(v) for v in np.geomspace(start, stop, count)]


def grid_points(grid: list) -> list:
    """
    Every combination of ``grid`` [(name, values)], the first name varying slowest.

    The ``model_error.*`` names form one axis, at the place of the first of them:
    each group's values with the other groups at 0, the all-zero point once.
    """
    names = [name for name, _ in grid]
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise ReplayError(f'--grid names {", ".join(repeated)} more than once')
    errors = [(n, v) for n, v in grid if n.startswith(MODEL_ERROR_PREFIX)]
    models = []
    for name, values in errors:
        for value in values:
            point = {n: 0.0 for n, _ in errors}
            point[name] = value
            if point not in models:
                models.append(point)
    axes = []
    for name, values in grid:
        if not name.startswith(MODEL_ERROR_PREFIX):
            axes.append([{name: v} for v in values])
        elif name == errors[0][0]:
            axes.append(models)
    return [{k: v for part in combo for k, v in part.items()}
            for combo in itertools.product(*axes)]


def _short(value) -> str:
    return f'{value:.6g}' if isinstance(value, float) else str(value)


def _label(point: dict) -> str:
    return ', '.join(f'{k.split(".", 1)[1] if k.startswith("observer.") else k}={_short(v)}'
                     for k, v in point.items())


def sweep(bag, grid: list, case: str = None, out_dir=None, write: bool = True,
          model: dict = None) -> dict:
    """
    Evaluate every combination of ``grid`` over ``bag``; write the outputs; return them.

    ``grid``: [(name, values)] as from :func:`parse_grid`. Returns a dict:
    ``points`` (each combination's changes, first name varying slowest),
    ``tunings`` (their resolved observer.* dicts, as replay reports them),
    ``rows`` (per point ``{WINDOW: {METRIC: value}}``, replay's "windows"),
    ``columns`` / ``table`` (the CSV's metric columns and values), ``best``,
    ``case``, ``grid``, ``window_times``, ``samples``, ``seconds`` (of the
    observer passes), ``groups`` (number of passes: one per vectorised hgo group, one
    per Kalman tuning) and ``paths`` (written
    files; none with ``write=False``). ``model``: ``robot.*`` values laid over the
    recorded tuning's robot before the grid (``--model FILE``, as replay's).
    """
    bag = Path(bag)
    points = grid_points(grid)
    if not points:
        raise ReplayError('--grid: no tuning to evaluate')
    recorded = {**recorded_tuning(bag), **(model or {})}
    resolved = []
    for point in points:
        try:
            resolved.append(resolve_tuning(recorded, point))
        except ReplayError as error:
            raise ReplayError(f'grid point {_label(point)}: {error}') from None
    _check_grid_is_read(grid, {params.method for params, _, _ in resolved})
    scenario = scenario_of(bag)
    history = history_of(bag, with_estimates=False)   # a sweep makes its own
    case, q_meas, qd_meas = case_measurements(history, scenario, case)
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    t_s, x = history.t_s, history.state
    windows = windows_of(scenario, t_s)
    if not windows:
        raise NoCutError(no_cut_message(bag, float(t_s[-1])))
    groups = {}
    for index, (params, _, _) in enumerate(resolved):
        groups.setdefault((params.method, params.form, params.substeps), []).append(index)
    rows = [None] * len(points)
    started = time.perf_counter()
    for (method, _, _), indices in groups.items():
        if method == 'hgo':
            # one vectorised pass; each tuning may assume its own model (model_error.*)
            results = observe_batch_metrics(q_meas, qd_meas, history.gamma_m,
                                            [resolved[i][0] for i in indices],
                                            [resolved[i][1] for i in indices], dt_s,
                                            t_s, x[:, :2], x[:, 2:4], history.force, windows)
        else:
            # the Kalman filters are not vectorised across tunings (each has its own gain
            # from its own Riccati solution): one replay pass per tuning
            results = [_method_metrics(q_meas, qd_meas, history, resolved[i][0],
                                       resolved[i][1], dt_s, windows) for i in indices]
        for i, row in zip(indices, results):
            rows[i] = row
    seconds = time.perf_counter() - started
    columns, table = _columns(rows)
    result = {
        'bag': str(bag), 'case': case, 'grid': {name: values for name, values in grid},
        'points': points, 'tunings': [tuning for _, _, tuning in resolved], 'rows': rows,
        'window_times': windows, 'columns': columns, 'table': table,
        'best': _best(points, columns, table), 'samples': len(t_s), 'seconds': seconds,
        'groups': sum(1 if method == 'hgo' else len(indices)
                      for (method, _, _), indices in groups.items()),
        'paths': {},
        'recorded': {name: recorded.get(name) for name, _ in grid},
    }
    if write:
        result['paths'] = write_outputs(result, Path(out_dir) if out_dir else bag / 'sweep')
    return result


def _check_grid_is_read(grid: list, methods: set) -> None:
    """
    Refuse a grid over an observer parameter that none of the swept methods reads.

    A gain grid (``a``) over a bag recorded with ``method: kalman`` would give one flat
    row per value, which reads as "the gain does not matter".
    """
    reads = observer_methods()
    for name, _ in grid:
        if not name.startswith('observer.') or name == 'observer.method':
            continue
        if not any(name in reads[method] for method in methods):
            who = [m for m, own in reads.items() if name in own]
            raise ReplayError(f'--grid {name}: not read by the swept method '
                              f'({", ".join(sorted(methods))}); add --grid method={",".join(who)}')


def _method_metrics(q_meas, qd_meas, history, params, robot, dt_s, windows) -> dict:
    """{WINDOW: {METRIC: value}} of one tuning of any method: replay's pass and metrics."""
    t_s, x = history.t_s, history.state
    q_hat, qd_hat, f_hat = observe_measurements(q_meas, qd_meas, history.gamma_m, params,
                                                robot, dt_s)
    return {name: metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat,
                                         qd_hat, f_hat, window)
            for name, window in windows.items()}


def _columns(rows: list) -> tuple:
    """Return the WINDOW.METRIC column names and the (tunings, columns) value table."""
    columns = []
    for window, row in rows[0].items():
        for metric, value in row.items():
            if isinstance(value, list):
                columns += [f'{window}.{metric}.{i + 1}' for i in range(len(value))]
            else:
                columns.append(f'{window}.{metric}')
    table = np.empty((len(rows), len(columns)))
    for r, per_window in enumerate(rows):
        values = []
        for row in per_window.values():
            for value in row.values():
                values += value if isinstance(value, list) else [value]
        table[r] = values
    return columns, table


def _best(points: list, columns: list, table: np.ndarray) -> dict:
    """Return {column: {"tuning": point, "value": smallest value}}, NaN rows ignored."""
    best = {}
    for c, column in enumerate(columns):
        values = table[:, c]
        if np.isnan(values).all():
            best[column] = {'tuning': None, 'value': None}
            continue
        r = int(np.nanargmin(values))
        best[column] = {'tuning': dict(points[r]), 'value': float(values[r])}
    return best


def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)


def _json_value(value):
    return None if isinstance(value, float) and not math.isfinite(value) else value


def write_outputs(result: dict, out_dir: Path) -> dict:
    """Write sweep.csv, sweep.json and sweep.png into ``out_dir``; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(result['grid'])
    paths = {'csv': out_dir / 'sweep.csv', 'json': out_dir / 'sweep.json',
             'png': out_dir / 'sweep.png'}
    with open(paths['csv'], 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(names + result['columns'])
        for point, values in zip(result['points'], result['table']):
            writer.writerow([_cell(point[n]) for n in names] + [repr(float(v)) for v in values])
    best = {column: {'tuning': entry['tuning'], 'value': _json_value(entry['value'])}
            for column, entry in result['best'].items()}
    document = {'best': best, 'grid': result['grid'], 'case': result['case'],
                'bag': result['bag'], 'windows': result['window_times'],
                'tunings': len(result['points']), 'samples': result['samples']}
    paths['json'].write_text(json.dumps(document, indent=2) + '\n')
    plot_sweep(result, paths['png'])
    return paths


def summary_window(result: dict) -> str:
    """Return the window the summary and the figure use: whole_cut if there is one."""
    windows = list(result['window_times'])
    return 'whole_cut' if 'whole_cut' in windows else windows[0]


def _gain_axis(result: dict) -> str:
    """Return the swept parameter drawn along x: the gain a if swept, else the first numeric."""
    numeric = [name for name, values in result['grid'].items()
               if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)]
    if 'observer.a' in numeric:
        return 'observer.a'
    return numeric[0] if numeric else next(iter(result['grid']))


def plot_sweep(result: dict, path: Path) -> Path:
    """
    Plot force, position and speed errors against the gain, one line per other value.

    A sweep of model errors is drawn against the relative error instead, one line
    per group (tools/model_error_plot.py).
    """
    if any(name.startswith(MODEL_ERROR_PREFIX) for name in result['grid']):
        from .model_error_plot import plot_sweep_model_error
        return plot_sweep_model_error(result, path)
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import ticker
    import matplotlib.pyplot as plt

    from .model_error_plot import log_ticks

    window = summary_window(result)
    x_name = _gain_axis(result)
    x_values = result['grid'][x_name]
    numeric_x = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x_values)
    others = [n for n in result['grid'] if n != x_name]
    lines = {}
    for r, point in enumerate(result['points']):
        key = tuple((n, _cell(point[n])) for n in others)
        lines.setdefault(key, []).append(r)
    col = {c: i for i, c in enumerate(result['columns'])}
    panels = [('force_err_rms_n', 'force error RMS, N', ('',)),
              ('q_err_max_rad', 'max link position error, rad', ('.1', '.2')),
              ('qd_err_max_rad_s', 'max link speed error, rad/s', ('.1', '.2'))]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for ax, (metric, ylabel, suffixes) in zip(axes, panels):
        for li, (key, indices) in enumerate(lines.items()):
            xs = [result['points'][r][x_name] for r in indices]
            if not numeric_x:
                xs = [x_values.index(v) for v in xs]
            order = np.argsort(xs)
            label = ', '.join(f'{n.split(".", 1)[-1]}={_short(result["points"][indices[0]][n])}'
                              for n, _ in key) or None
            for suffix, style in zip(suffixes, ('-', '--')):
                ys = result['table'][indices, col[f'{window}.{metric}{suffix}']]
                axis_label = label
                if len(suffixes) > 1:
                    axis_label = f'{label + ", " if label else ""}axis {suffix[1:]}'
                ax.plot(np.asarray(xs, dtype=float)[order], ys[order], style, marker='o',
                        ms=3, lw=1.2, color=colours[li % len(colours)], label=axis_label)
        recorded = result.get('recorded', {}).get(x_name)
        if numeric_x and isinstance(recorded, (int, float)) and not isinstance(recorded, bool):
            ax.axvline(recorded, color='k', ls=':', lw=1.0,
                       label=f'recorded {x_name.split(".", 1)[-1]}={_short(recorded)}')
        if numeric_x and min(x_values) > 0:
            ax.set_xscale('log')
            # the grid's values as ticks (a decade or less holds at most one power of ten;
            # the recorded value is the dotted line, named in the legend)
            ticks = sorted(set(x_values))
            if len(ticks) > 8:
                ticks = ticker.LogLocator(subs=(1.0, 2.0, 5.0)).tick_values(min(ticks),
                                                                            max(ticks))
            ax.xaxis.set_major_locator(ticker.FixedLocator(ticks))
            ax.xaxis.set_major_formatter(ticker.FormatStrFormatter('%.4g'))
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
            ax.tick_params(axis='x', labelrotation=30)
        if not numeric_x:
            ax.set_xticks(range(len(x_values)), [str(v) for v in x_values])
        ax.set_yscale('log', nonpositive='mask')
        log_ticks(ax.yaxis)   # two labelled ticks at least, also within a decade
        ax.set_xlabel(LABELS.get(x_name, x_name))
        ax.set_ylabel(ylabel)
        ax.grid(True, which='both', lw=0.3)
    if 2 * len(lines) <= 24:
        axes[-1].legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"observer sweep of {Path(result['bag']).name}: case {result['case']}, "
                 f'window {window}, {len(result["points"])} tunings')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def format_summary(result: dict) -> str:
    """Return the short text summary: size, speed, the best tuning per headline metric."""
    n_t = len(result['points'])
    rate = n_t * result['samples'] / result['seconds'] if result['seconds'] > 0 else float('inf')
    sizes = ', '.join(f'{n.split(".", 1)[-1]}: {len(v)}' for n, v in result['grid'].items())
    lines = [f"sweep of {n_t} tunings ({sizes}) over {result['bag']}, case {result['case']}: "
             f"{result['samples']} samples in {result['seconds']:.2f} s "
             f'({rate:.3g} tuning-samples/s, {result["groups"]} pass(es))']
    window = summary_window(result)
    for metric in SUMMARY_METRICS:
        for column in result['columns']:
            if column == f'{window}.{metric}' or column.startswith(f'{window}.{metric}.'):
                entry = result['best'][column]
                where = _label(entry['tuning']) if entry['tuning'] else 'no finite value'
                value = f"{entry['value']:.4g}" if entry['value'] is not None else 'nan'
                lines.append(f'  best {column:34s} {value:>11s} at {where}')
    if result['paths']:
        lines.append('wrote ' + ', '.join(str(p) for p in result['paths'].values()))
    return '\n'.join(lines)
