"""
Joint-mode damping and the real actuator (issue 20): zeta along the path and the tool error.

The paper's full milling pass through the in-process core loop (equal to the graph's
bag bit for bit), quantized position with measured speed, for each configuration:
the least damped closed-loop mode (zeta, from finite differences of one step of the
production loop, core/linearization.py) at the four frozen times of
docs/observer_control.md, and the tool error (max of along and across) over the
entry, the steady cut and after the last contact. Then the weld's torque margin
under the amplifier's limit. Prints markdown tables, then the last line
`damping_min_zeta: value` (the damped, estimated configuration, worst frozen time).

    .venv/bin/python bench/damping_table.py [--duration S] [--only NAME] [--no-fsw]
"""

import argparse
from dataclasses import replace
import sys
import time

import numpy as np

from flexjoint_ros.core import linearization as lin
from flexjoint_ros.core.metrics import tool_errors
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.simulation import _to_history, ClosedLoop
from flexjoint_ros.param_files import config_dir, load_scenario
from flexjoint_ros.tools.analysis import windows_of

# first contact at 0.5307 s, full engagement 0.675 s, exit from 8.197 s, last contact 8.342 s
POINTS = {'entry 0.54 s': 5400, 'engaging 0.62 s': 6200, 'steady 2.0 s': 20000,
          'exit 8.28 s': 82800}
# after the last contact: the exit's ringing first (the path decelerates from 8.65 s)
RINGING_S = 0.3
# 2 kHz current loop, a 10 V amplifier: the real actuator of issue 20
CURRENT_LOOP_RAD_S = 2.0 * np.pi * 2000.0
ACTUATOR = {'computation_delay_steps': 1, 'current_loop_bandwidth_rad_s': CURRENT_LOOP_RAD_S}
CONFIGS = {
    'paper (no correction)': ('none', 'none', {}),
    'corrected': ('estimated', 'none', {}),
    'corrected, damped': ('estimated', 'estimated', {}),
    'truth bound, damped': ('truth', 'truth', {}),
    'corrected, delay 1 + 2 kHz': ('estimated', 'none', ACTUATOR),
    'corrected, damped, delay 1 + 2 kHz': ('estimated', 'estimated', ACTUATOR),
    'corrected, damped, delay 1 + 2 kHz, 10 V': ('estimated', 'estimated',
                                                 {**ACTUATOR, 'voltage_limit_v': 10.0}),
    # the controller's speed feedforward (core/controller.py): no lag of the reference's
    # acceleration, the tool error that outlasted the cut in the path's deceleration
    'paper + speed feedforward': ('none', 'none', {'speed_feedforward': True}),
    'corrected, damped, speed feedforward': ('estimated', 'estimated',
                                             {'speed_feedforward': True}),
    'corrected, damped, speed feedforward, delay 1 + 2 kHz, 10 V': (
        'estimated', 'estimated', {**ACTUATOR, 'voltage_limit_v': 10.0,
                                   'speed_feedforward': True}),
}
CONTROLLER_KEYS = ('voltage_limit_v', 'speed_feedforward')
# the weld's torque margin under the amplifier's limit
FSW_CONFIGS = ('corrected, damped, delay 1 + 2 kHz, 10 V',
               'corrected, damped, speed feedforward, delay 1 + 2 kHz, 10 V')


def scenario_of(correction: str, damping: str, actuator: dict, scenario_file=None,
                duration_s: float = None):
    """Return the paper's scenario (or ``scenario_file``) with a configuration's modes."""
    overrides = {k: v for k, v in actuator.items() if k not in CONTROLLER_KEYS}
    if duration_s:
        overrides['duration_s'] = duration_s
    scenario = load_scenario(scenario_file, overrides=overrides)
    limit = actuator.get('voltage_limit_v', 0.0)
    return replace(scenario, correction=replace(scenario.correction, mode=correction),
                   damping=replace(scenario.damping, mode=damping),
                   controller=replace(scenario.controller, voltage_limit_v=(limit, limit),
                                      speed_feedforward=actuator.get(
                                          'speed_feedforward', False))).validate()


def frozen_time_zetas(scenario, points: dict) -> dict:
    """
    {point: (zeta, rad/s, spectral radius)} of the loop with exact measurements.

    Finite differences need a smooth loop: through the quantizer they would measure
    its steps (docs/observer_control.md's table is exact-measurement too).
    """
    loop = ClosedLoop(replace(scenario, encoder_case='exact'))
    out = {}
    for name, k in sorted(points.items(), key=lambda item: item[1]):
        while loop.k < k:
            loop.step()
        modes = lin.loop_modes(loop)
        out[name] = (modes['zeta'], modes['omega_rad_s'], modes['radius'])
    return out


def run(scenario):
    """Run the whole pass of ``scenario``; return its History."""
    loop = ClosedLoop(scenario)
    n_steps = int(round(scenario.run_duration_s / loop.dt_s)) + 1
    return _to_history([loop.step() for _ in range(n_steps)])


def tool_figures(history, scenario) -> dict:
    """Max tool error (worse of along and across), m, per window."""
    along, across = tool_errors(RobotModel(scenario.robot), history.state[:, :2],
                                scenario.path, history.t_s)
    worst = np.maximum(np.abs(along), np.abs(across))
    windows = windows_of(scenario, history.t_s)
    t = history.t_s
    out = {}
    for name in ('entry', 'steady_cut'):
        t0, t1 = windows[name]
        m = (t >= t0) & (t <= t1)
        out[name] = (float(np.abs(along[m]).max()), float(np.abs(across[m]).max()))
    last = windows['whole_cut'][1]
    for name, end in (('after_contact_0.3s', last + RINGING_S), ('after_contact', t[-1])):
        m = (t > last) & (t <= end)
        out[name] = float(worst[m].max()) if m.any() else float('nan')
    return out


def fsw_margin(correction: str, damping: str, actuator: dict, duration_s=None) -> dict:
    """Run the weld under the amplifier's limit: max |gamma_m| per axis against K_e V_max."""
    scenario = scenario_of(correction, damping, actuator, config_dir() / 'scenario_fsw.yaml',
                           duration_s)
    history = run(scenario)
    limit = np.array(scenario.controller.voltage_limit_v) * np.array(
        scenario.robot.torque_constants_nm_per_v)
    peak = np.abs(history.gamma_m).max(axis=0)
    windows = windows_of(scenario, history.t_s)
    t0, t1 = windows['weld']
    m = (history.t_s >= t0) & (history.t_s <= t1)
    weld_peak = np.abs(history.gamma_m[m]).max(axis=0)
    return {'limit_nm': limit.tolist(), 'peak_nm': peak.tolist(),
            'weld_peak_nm': weld_peak.tolist(), 'saturated_steps': int(
                (np.abs(history.gamma_m) >= limit * (1 - 1e-12)).any(axis=1).sum())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=None, help='simulated seconds')
    parser.add_argument('--only', action='append', default=None, help='configuration name')
    parser.add_argument('--no-fsw', action='store_true', help='skip the weld margin')
    args = parser.parse_args(argv)
    names = args.only or list(CONFIGS)
    results = {}
    for name in names:
        correction, damping, actuator = CONFIGS[name]
        started = time.monotonic()
        scenario = scenario_of(correction, damping, actuator, duration_s=args.duration)
        try:
            points = {p: k for p, k in POINTS.items()
                      if k * scenario.control_period_s < scenario.run_duration_s}
            zetas = frozen_time_zetas(scenario, points)
            results[name] = (zetas, tool_figures(run(scenario), scenario))
        except (ValueError, FloatingPointError, OverflowError, KeyError) as error:
            results[name] = ({}, {'diverged': str(error)})
        print(f'  {name:42s} {time.monotonic() - started:5.1f} s', file=sys.stderr, flush=True)
    print('| configuration | ' + ' | '.join(POINTS) + ' |')
    print('|---|' + '---|' * len(POINTS))
    for name, (zetas, _) in results.items():
        cells = [f'{zetas[p][0]:.3f} at {zetas[p][1]:.0f} rad/s' if p in zetas else '-'
                 for p in POINTS]
        print(f'| {name} | ' + ' | '.join(cells) + ' |')
    print()
    print('| configuration | entry along / across | steady along / across '
          f'| {RINGING_S:g} s after the last contact | after it, to the end |')
    print('|---|---|---|---|---|')
    for name, (_, tool) in results.items():
        if 'diverged' in tool:
            print(f"| {name} | diverged: {tool['diverged']} | | | |")
            continue
        entry, steady = tool['entry'], tool['steady_cut']
        print(f'| {name} | {entry[0]:.1e} / {entry[1]:.1e} | {steady[0]:.1e} / {steady[1]:.1e} '
              f"| {tool['after_contact_0.3s']:.1e} | {tool['after_contact']:.1e} |")
    for name in () if args.no_fsw else FSW_CONFIGS:
        started = time.monotonic()
        margin = fsw_margin(*CONFIGS[name])
        print(f'  fsw margin {time.monotonic() - started:5.1f} s', file=sys.stderr)
        print()
        print(f'| FSW seam, {name} | axis 1 | axis 2 |')
        print('|---|---|---|')
        for key in ('limit_nm', 'peak_nm', 'weld_peak_nm'):
            print(f'| {key} | {margin[key][0]:.3f} | {margin[key][1]:.3f} |')
        print(f"| steps at the limit | {margin['saturated_steps']} | |")
    key = 'corrected, damped'
    if key in results and results[key][0]:
        print(f'damping_min_zeta: {min(v[0] for v in results[key][0].values()):.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
