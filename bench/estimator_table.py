"""
Issue 10's goal table: the paper's observer and the Kalman filters on the paper's scenario.

The core loop (bit for bit the node graph's bag, test/ros/test_graph.py) runs the
whole paper pass once with the paper's measurements (12-bit position, measured
speed); every (case, estimator) is then an observer pass over that run's truth
and torques, as ``flexjoint paper-table`` makes its rows. For the encoder-only
case the closed loop is also run with the controller on the differenced speed
(``--case quantized_fd_speed``): the row an encoder-only axis really gives.

Per row: force error max over the whole cut, max / RMS over the steady cut, q
error max (whole cut, worse axis), force estimate max / RMS before contact
(true force 0; window tools/analysis.windows_of), and the contact-detection
delay (first contact to |F_hat| > 10 N). Prints a markdown table (docs/results.md)
and, last, ``name: value unit``.

    PYTHONPATH=. python bench/estimator_table.py [--ekf] [--duration S]
"""

import argparse
import time

import numpy as np

from flexjoint_ros.core import metrics
from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.simulation import measure, observe_measurements, simulate
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

# estimator label: observer parameters (the rest from config/observer.yaml's defaults)
ESTIMATORS = {
    'hgo': {'method': 'hgo'},
    'kalman': {'method': 'kalman'},                       # position only (the default)
    'kalman+speed': {'method': 'kalman', 'kalman_speed_noise_rad_s': 1e-4,
                     'kalman_force_rate_psd_n2_s3': 1e7},
    'kalman exact sensor': {'method': 'kalman', 'kalman_speed_noise_rad_s': 1e-6,
                            'kalman_position_noise_counts': 1e-3,
                            'kalman_force_rate_psd_n2_s3': 1e10},
    'kalman rw': {'method': 'kalman', 'kalman_force_rate_psd_n2_s3': 0.0,
                  'kalman_force_psd_n2_s': 30.0},     # random walk only: the first design
    'ekf': {'method': 'ekf'},
}
# which estimators each case's rows show
ROWS = {
    'exact': ('hgo', 'kalman', 'kalman+speed', 'kalman exact sensor'),
    'quantized_exact_speed': ('hgo', 'kalman', 'kalman+speed'),
    'quantized_fd_speed': ('hgo', 'kalman', 'kalman rw', 'ekf'),
}


def row_of(history, scenario, case, label, windows, measured=None) -> dict:
    """Run one estimator over one case's measurements; return its figures."""
    q_meas, qd_meas = measured or measure(history, scenario, case)
    params = ObserverParams(**ESTIMATORS[label]).validate()
    started = time.perf_counter()
    q_hat, qd_hat, f_hat = observe_measurements(q_meas, qd_meas, history.gamma_m, params,
                                                scenario.observer_robot,
                                                scenario.control_period_s)
    seconds = time.perf_counter() - started
    t_s, x = history.t_s, history.state
    w = {name: metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat, qd_hat,
                                      f_hat, window) for name, window in windows.items()}
    before = (t_s >= windows['before_contact'][0]) & (t_s <= windows['before_contact'][1])
    f_before = np.hypot(f_hat[before, 0], f_hat[before, 1])
    delay_s = metrics.contact_delay_s(t_s, f_hat, windows['whole_cut'][0])
    return {
        'whole_max': w['whole_cut']['force_err_max_n'],
        'steady_max': w['steady_cut']['force_err_max_n'],
        'steady_rms': w['steady_cut']['force_err_rms_n'],
        'q_max': max(w['whole_cut']['q_err_max_rad']),
        'q_steady': max(w['steady_cut']['q_err_max_rad']),
        'before_max': float(f_before.max()),
        'before_rms': float(np.sqrt(np.mean(f_before ** 2))),
        'delay_ms': float('nan') if delay_s is None else 1e3 * delay_s,
        'pass_s': seconds,
    }


def fmt(value: float) -> str:
    return f'{value:.3g}' if abs(value) < 1e4 else f'{value:.2e}'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=0.0, help='0: the whole pass')
    parser.add_argument('--no-ekf', action='store_true', help='skip the ekf (about 40 s)')
    args = parser.parse_args()
    overrides = {'duration_s': args.duration} if args.duration else {}
    rows = []
    started = time.perf_counter()
    scenario = load_scenario(overrides=overrides or None)
    history = simulate(scenario)
    windows = windows_of(scenario, history.t_s)
    print(f'closed loop {scenario.encoder_case}: {len(history)} steps in '
          f'{time.perf_counter() - started:.1f} s; windows '
          + ', '.join(f'{k} {v[0]:.4f}-{v[1]:.4f} s' for k, v in windows.items()), flush=True)
    for case, labels in ROWS.items():
        for label in labels:
            if label == 'ekf' and args.no_ekf:
                continue
            rows.append((case, 'passes', label, row_of(history, scenario, case, label, windows)))
            print('  ', case, label, {k: fmt(v) for k, v in rows[-1][3].items()}, flush=True)
    true_delay = metrics.contact_delay_s(history.t_s, history.force, windows['whole_cut'][0])
    print(f'the true force reaches {metrics.CONTACT_FORCE_N:g} N {1e3 * true_delay:.1f} ms '
          'after first contact', flush=True)
    fd = load_scenario(overrides=dict(overrides, encoder_case='quantized_fd_speed'))
    fd_history = simulate(fd)
    for label in ('hgo', 'kalman'):
        measured = (fd_history.measured_q_m, fd_history.measured_qd_m)
        rows.append(('quantized_fd_speed', 'FD closed loop', label,
                     row_of(fd_history, fd, 'quantized_fd_speed', label, windows, measured)))
        print('  ', 'fd loop', label, {k: fmt(v) for k, v in rows[-1][3].items()}, flush=True)
    print()
    print('| case | loop | estimator | F err max whole cut, N | steady max / RMS, N | '
          'q err max whole (steady), rad | before contact max / RMS, N | '
          'contact delay, ms | pass, s |')
    print('|---|---|---|---|---|---|---|---|---|')
    for case, loop, label, r in rows:
        print(f"| {case} | {loop} | {label} | {fmt(r['whole_max'])} | {fmt(r['steady_max'])} / "
              f"{fmt(r['steady_rms'])} | {r['q_max']:.2e} ({r['q_steady']:.1e}) | "
              f"{fmt(r['before_max'])} / {fmt(r['before_rms'])} | {r['delay_ms']:.1f} | "
              f"{r['pass_s']:.1f} |")
    encoder_only = next(r for c, loop, label, r in rows
                        if c == 'quantized_fd_speed' and label == 'kalman' and loop == 'passes')
    print(f"encoder_only_kalman_force_err_max_whole_cut: {encoder_only['whole_max']:.3g} N")


if __name__ == '__main__':
    main()
