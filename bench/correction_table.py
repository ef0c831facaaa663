"""
The tool-path correction's results table (docs/results.md): none / estimated / truth.

The paper's full milling pass through the in-process core loop (equal to the graph's
bag bit for bit) for each measurement case and correction mode; tool error along and
across the path, max and RMS, over the entry and the steady cut. Prints a markdown
table, then the last line `correction_steady_max_error: value m` (the paper's case,
estimated correction, worse of along and across).

    .venv/bin/python bench/correction_table.py [--duration S] [--json FILE]
"""

import argparse
from dataclasses import replace
import json
import sys
import time

import numpy as np

from flexjoint_ros.core.metrics import tool_errors
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.scenario import ENCODER_CASES
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

MODES = ('none', 'estimated', 'truth')
WINDOWS = ('entry', 'steady_cut')


def measure(case: str, mode: str, duration_s: float = None) -> dict:
    scenario = load_scenario(overrides={'encoder_case': case,
                                        **({'duration_s': duration_s} if duration_s else {})})
    scenario = replace(scenario, correction=replace(scenario.correction, mode=mode))
    return window_errors(scenario, simulate(scenario))


def window_errors(scenario, history) -> dict:
    """{window: {along|across_max|rms_m}}: the true tool's error over the entry, steady cut."""
    # the true tool: the plant's robot (the model's unless a true robot is given)
    along, across = tool_errors(RobotModel(scenario.plant_robot), history.state[:, :2],
                                scenario.path, history.t_s)
    windows = windows_of(scenario, history.t_s)
    out = {}
    for name in WINDOWS:
        t0, t1 = windows[name]
        m = (history.t_s >= t0) & (history.t_s <= t1)
        out[name] = {'along_max_m': float(np.abs(along[m]).max()),
                     'along_rms_m': float(np.sqrt(np.mean(along[m] ** 2))),
                     'across_max_m': float(np.abs(across[m]).max()),
                     'across_rms_m': float(np.sqrt(np.mean(across[m] ** 2)))}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=None, help='simulated seconds')
    parser.add_argument('--json', default=None, help='also write the figures as JSON')
    args = parser.parse_args(argv)
    results = {}
    for case in ENCODER_CASES:
        for mode in MODES:
            started = time.monotonic()
            try:
                results[f'{case}/{mode}'] = measure(case, mode, args.duration)
            except (ValueError, FloatingPointError, OverflowError) as error:
                results[f'{case}/{mode}'] = {'diverged': str(error)}
            print(f'  {case:22s} {mode:9s} {time.monotonic() - started:5.1f} s',
                  file=sys.stderr, flush=True)
    print('| measurements | correction | entry along max / rms | entry across max / rms '
          '| steady along max / rms | steady across max / rms |')
    print('|---|---|---|---|---|---|')
    for key, row in results.items():
        case, mode = key.split('/')
        if 'diverged' in row:
            print(f"| {case} | {mode} | diverged: {row['diverged']} | | | |")
            continue
        cells = [f"{row[w][f'{d}_max_m']:.1e} / {row[w][f'{d}_rms_m']:.1e}"
                 for w in WINDOWS for d in ('along', 'across')]
        print(f'| {case} | {mode} | ' + ' | '.join(cells) + ' |')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(results, stream, indent=2)
    steady = results['quantized_exact_speed/estimated']['steady_cut']
    worst = max(steady['along_max_m'], steady['across_max_m'])
    print(f'correction_steady_max_error: {worst:.3e} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
