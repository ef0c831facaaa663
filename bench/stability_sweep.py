"""
Every estimator with every correction (issue 19): frozen-time modes and tool errors.

For each method (hgo, kalman, ekf) x correction (estimated, truth) x measurement case
it supports (measured speed; the encoder alone, speed by differences), in milling and
in the weld:

- the least damped mode of the frozen-time closed loop (core/linearization.
  combination_modes: the production loop's one-step map by finite differences, the
  quantizer linearised as the identity), zeta and |z|max, at entry, engagement,
  steady cut and exit (milling) and plunge, dwell, seam start, seam and retract (weld);
- the tool error, max of along and across, in the windows that judge it: milling
  entry and steady cut over 1.5 s (entry and 0.8 s of cut); weld plunge and dwell (at
  rest) and the seam (1.75 s to the end) over 2.5 s, with the quantized encoder.

A combination the correction refuses at start (core/correction.refusal) is listed as
refused. The last line: `kalman_encoder_alone_steady_tool_error: value m`.

    .venv/bin/python bench/stability_sweep.py [--only-modes | --only-errors]
        [--process milling,fsw] [--methods hgo,kalman,ekf] [--modes none,estimated,truth]
        [--cases 'speed,encoder alone'] [--json FILE] [--tables FILE,FILE]
"""

import argparse
from dataclasses import replace
import json
import sys
import time

import numpy as np

from flexjoint_ros.core import linearization as lin
from flexjoint_ros.core.metrics import tool_errors
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.scenario import load_scenario
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.tools.analysis import windows_of

SCENARIOS = {'milling': None, 'fsw': 'config/scenario_fsw.yaml'}
CASES = {'speed': 'quantized_exact_speed', 'encoder alone': 'quantized_fd_speed'}
POINTS = {
    # first contact 0.5307 s, full engagement 0.675 s, exit from 8.197 s (milling)
    'milling': {'entry': 5400, 'engaging': 6200, 'steady': 20000, 'exit': 82800},
    # plunge 0-1 s, dwell 1-1.5 s, the seam's ramp 1.5-1.75 s, retract from 8.0 s
    'fsw': {'plunge': 5000, 'dwell': 12500, 'seam start': 16000, 'seam': 40000,
            'retract': 80500},
}
ERROR_RUN_S = {'milling': 1.5, 'fsw': 2.5}
FSW_WINDOWS = {'plunge': (0.0, 1.0), 'dwell': (1.0, 1.5), 'seam': (1.75, 2.5)}


def combination(process: str, method: str, mode: str, case: str, duration_s=None):
    """Return the scenario of one combination (ValueError if the correction refuses it)."""
    overrides = {'encoder_case': CASES[case]}
    if duration_s:
        overrides['duration_s'] = duration_s
    scenario = load_scenario(SCENARIOS[process], overrides)
    return replace(scenario, observer=replace(scenario.observer, method=method),
                   correction=replace(scenario.correction, mode=mode)).validate()


def tool_error(scenario, process: str) -> dict:
    """Max of |along| and |across| (m) in each window of ``process``."""
    history = simulate(scenario)
    along, across = tool_errors(RobotModel(scenario.robot), history.state[:, :2],
                                scenario.path, history.t_s)
    worst = np.maximum(np.abs(along), np.abs(across))
    windows = FSW_WINDOWS if process == 'fsw' else {
        k: v for k, v in windows_of(scenario, history.t_s).items()
        if k in ('entry', 'steady_cut')}
    t = history.t_s
    return {name: float(worst[(t >= a) & (t <= b)].max()) for name, (a, b) in windows.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--only-modes', action='store_true')
    parser.add_argument('--only-errors', action='store_true')
    parser.add_argument('--process', default='milling,fsw')
    parser.add_argument('--methods', default='hgo,kalman,ekf')
    parser.add_argument('--modes', default='none,estimated,truth')
    parser.add_argument('--cases', default=','.join(CASES))
    parser.add_argument('--json', type=str, default=None)
    parser.add_argument('--tables', type=str, default=None,
                        help='print the tables of these JSON files (comma-separated) only')
    args = parser.parse_args(argv)
    if args.tables:
        rows = []
        for path in args.tables.split(','):
            with open(path, encoding='utf-8') as source:
                rows += json.load(source)
        print_tables(rows)
        return 0
    rows = []
    for process in args.process.split(','):
        for method in args.methods.split(','):
            for case in args.cases.split(','):
                for mode in args.modes.split(','):
                    row = {'process': process, 'method': method, 'case': case, 'mode': mode}
                    rows.append(row)
                    try:
                        combination(process, method, mode, case)
                    except ValueError as error:
                        row['refused'] = str(error)
                        print(f'{process} {method} {case} {mode}: refused', file=sys.stderr)
                        continue
                    started = time.time()
                    if not args.only_errors and mode != 'none':
                        row['modes'] = lin.combination_modes(
                            combination(process, method, mode, case), POINTS[process])
                    if not args.only_modes:
                        row['tool_error_m'] = tool_error(combination(
                            process, method, mode, case, ERROR_RUN_S[process]), process)
                    print(f'{process} {method} {case} {mode}: {time.time() - started:.0f} s',
                          file=sys.stderr, flush=True)
                    if args.json:           # after each row: a long sweep stopped keeps it
                        write_json(args.json, rows)
    if args.json:
        write_json(args.json, rows)
    print_tables(rows)
    key = [r for r in rows if r['process'] == 'milling' and r['method'] == 'kalman'
           and r['case'] == 'encoder alone' and r['mode'] == 'estimated']
    if key and 'tool_error_m' in key[0]:
        steady = key[0]['tool_error_m']['steady_cut']
        print(f'kalman_encoder_alone_steady_tool_error: {steady:.3g} m')
    return 0


def write_json(path: str, rows) -> None:
    with open(path, 'w', encoding='utf-8') as out:
        json.dump(rows, out, indent=1)


def print_tables(rows) -> None:
    """Markdown: the least damped mode per combination and point, then the tool errors."""
    for process in dict.fromkeys(r['process'] for r in rows):
        points = list(POINTS[process])
        mine = [r for r in rows if r['process'] == process]
        if any('modes' in r for r in mine):
            print(f'\n{process}: least damped mode, zeta at omega rad/s (|z|max)\n')
            print('| method | case | correction | ' + ' | '.join(points) + ' |')
            print('|---' * (3 + len(points)) + '|')
            for r in mine:
                if 'modes' not in r:
                    continue
                cells = [f"{m['zeta']:.3f} at {m['omega_rad_s']:.0f} ({m['radius']:.5f})"
                         for m in (r['modes'][p] for p in points)]
                print(f"| {r['method']} | {r['case']} | {r['mode']} | " + ' | '.join(cells)
                      + ' |')
        if any('tool_error_m' in r or 'refused' in r for r in mine):
            windows = ['plunge', 'dwell', 'seam'] if process == 'fsw' else \
                ['entry', 'steady_cut']
            print(f'\n{process}: tool error, max of along and across, m\n')
            print('| method | case | correction | ' + ' | '.join(windows) + ' |')
            print('|---' * (3 + len(windows)) + '|')
            for r in mine:
                if 'refused' in r:
                    cells = ['refused at start'] * len(windows)
                elif 'tool_error_m' in r:
                    cells = [f"{r['tool_error_m'][w]:.2e}" for w in windows]
                else:
                    continue
                print(f"| {r['method']} | {r['case']} | {r['mode']} | " + ' | '.join(cells)
                      + ' |')


if __name__ == '__main__':
    sys.exit(main())
