"""
Benchmark: tuning-samples per second of the batched observer (the ``flexjoint sweep`` pass).

Simulates the paper scenario's first 2 s in process (ramp, first contact,
cut), then runs T = 1, 8, 64, 256 tunings (a log-spaced from 500 to 5000
rad/s) over its quantized measurements with
``observer_batch.observe_batch_metrics``, the metrics-only path a sweep
uses (estimates and the paper table's window metrics, chunk by chunk), best
of three, wall clock (and, for a loaded machine, per CPU second). Prints
the observer-only rate too, and the scalar HighGainObserver (one tuning)
for reference; the figure on the last line is ``sweep_speed_64: value
tuning-samples/s`` (wall clock, metrics included). Target >= 1e6.
"""

import sys
import time

import numpy as np

from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.observer_batch import BatchObserver, observe_batch_metrics
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.simulation import observe_measurements, simulate
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

SIM_S = 2.0
SIZES = (1, 8, 64, 256)
REPEATS = 3


def _best(function, repeats=REPEATS) -> tuple:
    """Return the best wall-clock and the best CPU seconds of ``repeats`` calls."""
    wall = cpu = float('inf')
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        function()
        wall = min(wall, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    return wall, cpu


def main() -> int:
    scenario = load_scenario(overrides={'duration_s': SIM_S})
    history = simulate(scenario)
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    n = len(history)
    t_s, x = history.t_s, history.state
    windows = windows_of(scenario, t_s)
    args = (history.measured_q_m, history.measured_qd_m, history.gamma_m)
    model = RobotModel(scenario.observer_robot)
    print(f'{SIM_S:.1f} s simulated, {n} samples, windows {", ".join(windows)}; '
          f'best of {REPEATS}')
    scalar, _ = _best(lambda: observe_measurements(*args, ObserverParams(),
                                                   scenario.observer_robot, dt_s))
    print(f'  scalar HighGainObserver, 1 tuning: {n / scalar:10.4g} samples/s')
    rates = {}
    for size in SIZES:
        params = [ObserverParams(a=a) for a in np.geomspace(500.0, 5000.0, size).tolist()]

        def observer_only():
            batch = BatchObserver(params, model)
            batch.reset(args[0][0], args[1][0])
            for _ in batch.run(*args, dt_s):
                pass

        def metrics_path():
            observe_batch_metrics(*args, params, scenario.observer_robot, dt_s, t_s, x[:, :2],
                                  x[:, 2:4], history.force, windows)

        only, _ = _best(observer_only)
        full, full_cpu = _best(metrics_path)
        rates[size] = size * n / full
        print(f'  T = {size:3d}: {size * n / only:10.4g} tuning-samples/s observer only, '
              f'{rates[size]:10.4g} with metrics ({1e6 * full / n:6.1f} us per step; '
              f'CPU time: {size * n / full_cpu:10.4g})')
    print(f'sweep_speed_64: {rates[64]:.4g} tuning-samples/s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
