"""
Robustness of the closed loop to a wrong model (issue 20, item 3, without damping).

The plant is true (Table 1, ``Scenario.plant_robot``); every model user (the
controller's gains, the tool-path correction, the observer) assumes the model with
one parameter group off by e (core/model_error.py: stiffness, rotor_inertia,
link_mass, joint_friction, motor_friction) at -20, -10, +10, +20 %. The paper's
full milling pass through the in-process core loop (equal to the graph's bag bit for
bit, test_estimator_graph.py) for two estimators on their sensors:

- ``hgo``: the paper's observer, quantized position with measured speed
  (``quantized_exact_speed``, the paper's closed loop);
- ``kalman``: the Kalman filter on the encoder alone (``quantized_fd_speed``: the
  controller's speed by differences too), config/observer.yaml's position-only tuning;

each with no correction, with ``--correction estimated`` and, ``damped``, with the
correction and the joint-mode damping from the same estimates (``damping.mode
estimated``, core/damping.py) on the same wrong model (``*_ff``: with the controller's
speed feedforward too). Metrics: the tool error
along / across the path, max over the entry and over the steady cut.

Prints the progress on stderr, two markdown tables (steady cut, entry: the worse of
along and across in each cell) and the goal checks of issue 20 (the corrected loop at
+-20 % never worse than the uncorrected one with the same model; at +-10 % a steady cut
<= 1e-4 m), then the last line
``robustness_corrected_steady_worst_10pct: value m`` (the corrected loop's worst
steady-cut max, along or across, over every group at +-10 % and both estimators).
A run is a full pass, 40-60 s of CPU on this machine (up to 115 s of wall time when
it is shared): the 84 runs take 30-60 min on 2 workers. ``--log FILE`` appends each
finished run as a JSON line and ``--resume FILE`` skips the runs such a file holds;
``--only EST:MODE,..`` runs those rows first and alone (e.g. ``kalman:estimated``).

    .venv/bin/python bench/robustness.py [--duration S] [--workers N] [--groups G,..]
                                         [--only EST:MODE,..] [--log FILE] [--resume FILE]
                                         [--json FILE]
"""

import argparse
from dataclasses import replace
import json
import multiprocessing
from pathlib import Path
import sys
import time

from correction_table import window_errors
import numpy as np

from flexjoint_ros.core import identification as ident, model_error
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import config_dir, load_scenario

ERRORS = (-0.2, -0.1, 0.1, 0.2)
# estimator: (observer.method, the closed loop's measurement case)
ESTIMATORS = {'hgo': ('hgo', 'quantized_exact_speed'),
              'kalman': ('kalman', 'quantized_fd_speed')}
# correction mode: (correction.mode, damping.mode)
MODES = {'none': ('none', 'none'), 'estimated': ('estimated', 'none'),
         'damped': ('estimated', 'estimated'),
         # the model identified first (issue 21): the identification run on the wrong model
         # (its gains, plant true), `flexjoint identify`'s fit from it, then the loop on it
         'identified': ('estimated', 'none'), 'identified_damped': ('estimated', 'estimated')}
# a mode's tuning apart from the defaults, {group: {field: value}}: the robust design of
# bench/robust_design.py (the Kalman filter's force through a 10 rad/s filter, with or
# without a damping C = (30, 0.6): every mode stable over +-20 % in K, J_m and the masses);
# the hgo's force filter is not the Kalman one's, so its rows are estimated's (and damped's
# with that C)
TUNING = {'robust': {'correction': {'kalman_force_filter_rad_s': 10.0}},
          # the table's design: the fastest filter whose rows meet both goals (its frozen-time
          # entry has a growing mode at K -20 % that the pass crosses: full pass 2.0e-4 m)
          'robust_27': {'correction': {'kalman_force_filter_rad_s': 27.0}},
          'robust_damped': {'correction': {'kalman_force_filter_rad_s': 10.0},
                            'damping': {'link_damping_nms_per_rad': (30.0, 0.6)}}}
# the controller's speed feedforward (core/controller.py) on top: it reads only the gear
# ratio and the corrected reference, so a wrong model should move its rows little
TUNING.update({'damped_ff': {'controller': {'speed_feedforward': True}},
               'robust_27_ff': {**TUNING['robust_27'],
                                'controller': {'speed_feedforward': True}}})
MODES.update({'robust': ('estimated', 'none'), 'robust_damped': ('estimated', 'estimated'),
              'robust_27': ('estimated', 'none'), 'damped_ff': ('estimated', 'estimated'),
              'robust_27_ff': ('estimated', 'none')})
# the identified models, kept: one identification run (27 s simulated) per group and error
IDENTIFIED = Path('bags/robustness/identified')
WINDOWS = ('steady_cut', 'entry')      # the table's order; correction_table measures both
STEADY_GOAL_M = 1e-4           # issue 20: at +-10 % in any group, steady cut <= 1e-4 m


def identified_robot(group: str, error: float):
    """
    Return the robot `flexjoint identify` gives when the model is off by ``error`` in ``group``.

    config/scenario_identify.yaml through the core loop (the graph's bag bit for bit,
    test_identify_graph.py) with the plant true and the loop's gains on the wrong model,
    then core.identification from that model (K, J_m, f_m, f_q; the rest, the link masses
    among it, stays the wrong model's). Kept in IDENTIFIED.
    """
    kept = IDENTIFIED / f'{group}_{100 * error:+.0f}.json'
    scenario = model_error.on_assumed_model(
        load_scenario(config_dir() / 'scenario_identify.yaml'), {group: error})
    if kept.is_file():
        return ident.with_parameters(scenario.robot, json.loads(kept.read_text()))
    history = simulate(scenario)
    result = ident.identify(history.measured_q_m, history.gamma_m, scenario.control_period_s,
                            scenario.excitation, scenario.robot)
    IDENTIFIED.mkdir(parents=True, exist_ok=True)
    kept.write_text(json.dumps(result.values.tolist()))
    return result.robot


def scenario_of(estimator: str, mode: str, group: str, error: float, duration_s=None):
    """Return the scenario: the plant on Table 1, every model user on the assumed model."""
    method, case = ESTIMATORS[estimator]
    overrides = {'encoder_case': case, **({'duration_s': duration_s} if duration_s else {})}
    base = model_error.on_assumed_model(load_scenario(overrides=overrides),
                                        {group: error} if group else {})
    if mode.startswith('identified') and group:
        model = identified_robot(group, error)
        base = replace(base, robot=model, observer_robot=model)
    return replace(base, observer=replace(base.observer, method=method),
                   correction=replace(base.correction, mode=MODES[mode][0],
                                      **TUNING.get(mode, {}).get('correction', {})),
                   damping=replace(base.damping, mode=MODES[mode][1],
                                   **TUNING.get(mode, {}).get('damping', {})),
                   controller=replace(base.controller,
                                      **TUNING.get(mode, {}).get('controller', {}))).validate()


def run(key: tuple) -> tuple:
    """Run one loop; return (key, {window: {'along_max_m', 'across_max_m'}} or 'diverged')."""
    estimator, mode, group, error, duration_s = key
    scenario = scenario_of(estimator, mode, group, error, duration_s)
    started = time.monotonic()
    try:
        with np.errstate(over='raise', invalid='raise'):
            history = simulate(scenario)
    # ArithmeticError: a float overflow and the estimator's NonFiniteEstimateError too (which
    # a worker must not send back raised: its pickle does not rebuild, and the pool dies)
    except (ValueError, ArithmeticError) as failure:
        return key, {'diverged': ' '.join(str(failure).split())[:80]}, time.monotonic() - started
    if not np.all(np.isfinite(history.state)):
        return key, {'diverged': 'non-finite state'}, time.monotonic() - started
    return key, window_errors(scenario, history), time.monotonic() - started


def worst(row: dict, window: str) -> float:
    """Return the worse of along and across over ``window`` (inf for a diverged loop)."""
    if 'diverged' in row:
        return float('inf')
    if 'worst_m' in row[window]:      # a resumed run logged by its worst value alone
        return row[window]['worst_m']
    return max(row[window]['along_max_m'], row[window]['across_max_m'])


def bound_of(results: dict, estimator: str, group: str, error: float) -> float:
    """
    Return issue 20's bound on a corrected steady cut at ``error``, m.

    At +-10 % (and the exact model) 1e-4 m; at +-20 % the uncorrected loop's steady cut with
    the same model (the exact model's when that was not run).
    """
    if abs(error) < 0.15:
        return STEADY_GOAL_M
    return worst(results.get((estimator, 'none', group, error))
                 or results[(estimator, 'none', None, 0.0)], 'steady_cut')


def cell(row, window: str, bound: float = None) -> str:
    """
    Return a table cell: the worse of along and across, 'diverged', or 'not run'.

    With a ``bound`` the verdict follows: ``better`` (within it) or ``worse``.
    """
    if row is None:
        return 'not run'
    if 'diverged' in row:
        return 'diverged'
    if bound is None:
        return f'{worst(row, window):.1e}'
    return f"{worst(row, window):.1e} {'better' if worst(row, window) <= bound else 'worse'}"


def tables(results: dict, groups, modes=tuple(MODES)) -> list:
    """Markdown lines: per window, a row per estimator, correction and group."""
    lines = []
    for window in WINDOWS:
        title = 'steady cut' if window == 'steady_cut' else 'entry'
        lines += ['', f'Tool error max, the worse of along and across (m), {title}; plant '
                  'Table 1, every model user on the model with one group scaled by 1 + e:', '',
                  '| estimator | correction | group | e = -20 % | -10 % | exact model | +10 % '
                  '| +20 % |', '|---|---|---|---|---|---|---|---|']
        if window == 'steady_cut':
            lines[-2:-2] = ['Verdicts: at +-10 % and the exact model `better` is <= 1e-4 m, '
                            'at +-20 % no worse than the uncorrected loop on the same model.',
                            '']
        for estimator in ESTIMATORS:
            for mode in modes:
                exact = results.get((estimator, mode, None, 0.0))
                judged = window == 'steady_cut' and mode != 'none' \
                    and (estimator, 'none', None, 0.0) in results
                for group in groups:
                    cells = [cell(results.get((estimator, mode, group, e)), window,
                                  bound_of(results, estimator, group, e) if judged else None)
                             for e in ERRORS]
                    cells.insert(2, cell(exact, window, STEADY_GOAL_M if judged else None))
                    lines.append(f'| {estimator} | {mode} | {group} | ' + ' | '.join(cells)
                                 + ' |')
    return lines


def verdict(ran: bool, misses: list) -> str:
    """Return 'not run', 'met', or 'missed in N: ...' for one goal."""
    if not ran:
        return 'not run'
    return 'met' if not misses else f'missed in {len(misses)}: ' + '; '.join(misses)


def goal_lines(results: dict, groups, corrected_mode: str = 'estimated') -> tuple:
    """Return (lines, worst corrected steady at +-10 %) of issue 20's robustness goals."""
    lines = ['', f'Goals (issue 20, for the corrected loop, {corrected_mode}):']
    worst_10 = float('nan')     # no run at +-10 %: no figure, not a pass
    for estimator in ESTIMATORS:
        worse, over, ran = [], [], set()
        for group in groups:
            for e in ERRORS:
                row = results.get((estimator, corrected_mode, group, e))
                if row is None:
                    continue
                ran.add(abs(e))
                corrected = worst(row, 'steady_cut')
                # the uncorrected loop with the same model, else (not run) with the exact one
                plain = worst(results.get((estimator, 'none', group, e))
                              or results[(estimator, 'none', None, 0.0)], 'steady_cut')
                if abs(e) == 0.2 and corrected > plain:
                    worse.append(f'{group} {100 * e:+.0f} % ({corrected:.1e} > {plain:.1e} m)')
                if abs(e) == 0.1:
                    worst_10 = corrected if not worst_10 >= corrected else worst_10
                    if corrected > STEADY_GOAL_M:
                        over.append(f'{group} {100 * e:+.0f} % ({corrected:.1e} m)')
        lines.append(f'- {estimator}, +-20 %, never worse than uncorrected: '
                     + verdict(0.2 in ran, worse))
        lines.append(f'- {estimator}, +-10 %, steady cut <= {STEADY_GOAL_M:.0e} m: '
                     + verdict(0.1 in ran, over))
    return lines, worst_10


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds (default: the whole pass)')
    parser.add_argument('--workers', type=int, default=2, help='processes, at most 2')
    parser.add_argument('--groups', default=','.join(model_error.GROUPS),
                        help='model-error groups, comma separated')
    parser.add_argument('--modes', default=','.join(MODES),
                        help=f'correction modes, comma separated: {", ".join(MODES)}')
    parser.add_argument('--json', default=None, help='also write the results as JSON')
    parser.add_argument('--only', default=None, metavar='EST:MODE,..',
                        help='run only these rows (the exact models always)')
    parser.add_argument('--errors', default=','.join(f'{e:g}' for e in ERRORS),
                        help='the model errors of the rows, comma separated (of -0.2,-0.1,'
                        '0.1,0.2)')
    parser.add_argument('--log', default=None, help='append each finished run (JSON lines)')
    parser.add_argument('--resume', default=None, help='skip the runs of such a log')
    args = parser.parse_args(argv)
    modes = [m for m in args.modes.split(',') if m]
    for mode in modes:
        if mode not in MODES:
            parser.error(f'--modes: {mode!r} is none of {", ".join(MODES)}')
    groups = [g for g in args.groups.split(',') if g]
    model_error.validate({g: 0.0 for g in groups})
    rows = [(est, mode) for est in ESTIMATORS for mode in modes]
    if args.only:
        rows = [tuple(item.split(':')) for item in args.only.split(',')]
        unknown = [r for r in rows if len(r) != 2 or r[0] not in ESTIMATORS or r[1] not in MODES]
        if unknown:
            parser.error(f'--only: unknown row {":".join(unknown[0])}')
    keys = [(est, mode, None, 0.0, args.duration) for est in ESTIMATORS for mode in modes]
    errors = [float(e) for e in args.errors.split(',') if e]
    if not set(errors) <= set(ERRORS):
        parser.error(f'--errors: each of {", ".join(f"{e:g}" for e in ERRORS)}')
    keys += [(est, mode, group, e, args.duration) for est, mode in rows
             for group in groups for e in errors]
    results = {}
    if args.resume:
        with open(args.resume, encoding='utf-8') as stream:
            for line in stream:
                item = json.loads(line)
                results[tuple(item['key'])] = item['row']
        keys = [k for k in keys if k[:4] not in results]
    started = time.monotonic()
    workers = max(1, min(2, args.workers))    # a shared 2-core machine
    with multiprocessing.Pool(workers) as pool:
        for done, (key, row, seconds) in enumerate(pool.imap_unordered(run, keys), 1):
            results[key[:4]] = row
            if args.log:
                with open(args.log, 'a', encoding='utf-8') as stream:
                    stream.write(json.dumps({'key': list(key[:4]), 'row': row}) + '\n')
            label = f'{key[0]} {key[1]} ' + (f'{key[2]} {100 * key[3]:+.0f} %' if key[2]
                                              else 'exact model')
            verdict = row.get('diverged') or \
                f"steady {worst(row, 'steady_cut'):.2e} m, entry {worst(row, 'entry'):.2e} m"
            print(f'  [{done:3d}/{len(keys)}] {label:40s} {verdict}  ({seconds:5.1f} s; '
                  f'{time.monotonic() - started:6.0f} s in all)', file=sys.stderr, flush=True)
    print('\n'.join(tables(results, groups, modes)))
    worst_10 = float('nan')
    if 'none' in modes:
        # the goals compare with the uncorrected loop; the last line is the first corrected
        # mode's (estimated, else damped)
        for corrected_mode in [m for m in modes if m != 'none'][::-1]:
            lines, worst_10 = goal_lines(results, groups, corrected_mode)
            print('\n'.join(lines))
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump([{'estimator': k[0], 'correction': k[1], 'group': k[2], 'error': k[3],
                        **row} for k, row in results.items()], stream, indent=2)
    print(f'robustness_corrected_steady_worst_10pct: {worst_10:.3e} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
