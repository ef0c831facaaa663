"""
Benchmark: samples per second of a metrics-only ``flexjoint replay`` of one tuning.

Usage: ``bench/replay_speed.py [BAG]``. Without BAG it records one first
(``flexjoint run --duration 0.8 --no-report`` into a temporary directory,
about 15 s). Times ``replay.replay(bag, {'observer.a': 1500})`` end to end,
bag reading included and no bag written, best of three; prints where the
time goes (bag reading, the scalar observer, windows and metrics) and, for
comparison, the same replay through ``observer_batch`` with T = 1, and the
library baseline: the five topics a replay reads, into the same arrays, through
rosbags' AnyReader and through the mcap library's reader (each with rosbags'
CDR deserializer), against ours (``history_of``), on the same bag in the same
run. The figure on the last line is ``replay_speed: value samples/s``. Target
>= 50000.
"""

import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from flexjoint_ros.core import metrics
from flexjoint_ros.core.observer_batch import observe_batch_metrics
from flexjoint_ros.core.simulation import observe_measurements
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.tools.analysis import windows_of
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.replay import recorded_tuning, replay, resolve_tuning

REPO = Path(__file__).resolve().parents[1]
REPLAY_TOPICS = ('/plant/joint_states', '/plant/motor_states', '/motor_encoder/joint_states',
                 '/axis_controller/motor_torque', '/process_force/wrench')
CHANGES = {'observer.a': 1500}
REPEATS = 3
TARGET = 50_000


def record(bag: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    print(f'recording {bag} (flexjoint run --duration 0.8) ...', file=sys.stderr, flush=True)
    result = subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag',
                             str(bag), '--duration', '0.8', '--no-report'], env=env, cwd=REPO,
                            capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f'flexjoint run failed:\n{result.stderr[-3000:]}')


def _best(function):
    best, value = float('inf'), None
    for _ in range(REPEATS):
        start = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - start)
    return best, value


def batch_replay(bag) -> int:
    """Replay through BatchObserver with T = 1 (same reading, windows and metrics)."""
    scenario, history = scenario_of(bag), history_of(bag, with_estimates=False)
    params, robot, _ = resolve_tuning(recorded_tuning(bag), CHANGES)
    t_s, x = history.t_s, history.state
    observe_batch_metrics(history.measured_q_m, history.measured_qd_m, history.gamma_m,
                          [params], robot, ns_to_s(period_ns(scenario.control_period_s)), t_s,
                          x[:, :2], x[:, 2:4], history.force, windows_of(scenario, t_s))
    return len(t_s)


def _arrays(msg) -> list:
    if hasattr(msg, 'wrench'):
        f = msg.wrench.force
        return [f.x, f.y, f.z]
    return [*msg.position, *msg.velocity, *msg.effort]


def read_with_rosbags(bag) -> int:
    """Read the replay's topics into arrays with rosbags' AnyReader and deserializer."""
    from rosbags.highlevel import AnyReader

    rows = {}
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic in REPLAY_TOPICS]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            rows.setdefault(connection.topic, []).append(_arrays(msg))
    return sum(len(np.array(r)) for r in rows.values())


def read_with_mcap(bag) -> int:
    """Read the replay's topics into arrays with mcap's reader, rosbags' deserializer."""
    from mcap.reader import make_reader

    from flexjoint_ros.bag.writer import typestore

    store = typestore()
    rows = {}
    with open(next(Path(bag).glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(topics=list(REPLAY_TOPICS)):
            msg = store.deserialize_cdr(message.data, schema.name)
            rows.setdefault(channel.topic, []).append(_arrays(msg))
    return sum(len(np.array(r)) for r in rows.values())


def main(argv) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(argv[1]) if len(argv) > 1 else Path(tmp) / 'bag'
        if len(argv) <= 1:
            record(bag)
        seconds, result = _best(lambda: replay(bag, CHANGES))
        n = len(result['_estimates'][0])
        # where the time goes
        def read():
            scenario, history = scenario_of(bag), history_of(bag, with_estimates=False)
            return scenario, history, resolve_tuning(recorded_tuning(bag), CHANGES)

        reading, (scenario, history, (params, robot, _)) = _best(read)
        dt_s = ns_to_s(period_ns(scenario.control_period_s))
        args = (history.measured_q_m, history.measured_qd_m, history.gamma_m)
        observer, (q_hat, qd_hat, f_hat) = _best(
            lambda: observe_measurements(*args, params, robot, dt_s))
        t_s, x = history.t_s, history.state

        def windows_and_metrics():
            windows = windows_of(scenario, t_s)
            for window in windows.values():
                metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat, qd_hat,
                                       f_hat, window)
            return windows

        rest, windows = _best(windows_and_metrics)
        batch, _ = _best(lambda: batch_replay(bag))
        batch_observer, _ = _best(lambda: observe_batch_metrics(
            *args, [params], robot, dt_s, t_s, x[:, :2], x[:, 2:4], history.force, windows))
        ours, _ = _best(lambda: history_of(bag, with_estimates=False))
        with_rosbags, _ = _best(lambda: read_with_rosbags(bag))
        with_mcap, _ = _best(lambda: read_with_mcap(bag))
    rate = n / seconds
    print(f'bag {bag}: {n} samples; replay of observer.a = 1500, best of {REPEATS}')
    print(f'  replay end to end      {seconds:7.3f} s  {rate:10.0f} samples/s')
    print(f'    bag reading          {reading:7.3f} s  {n / reading:10.0f} samples/s '
          '(scenario, history, recorded tuning)')
    print(f'    scalar observer      {observer:7.3f} s  {n / observer:10.0f} samples/s')
    print(f'    windows and metrics  {rest:7.3f} s')
    print(f'  BatchObserver T = 1    {batch:7.3f} s  {n / batch:10.0f} samples/s end to end, '
          f'{n / batch_observer:.0f} samples/s observer and metrics alone')
    print(f'  the {len(REPLAY_TOPICS)} replay topics into arrays (library baseline, same bag):')
    for name, seconds_read in (('ours (history_of)', ours),
                               ("rosbags' AnyReader + deserialize_cdr", with_rosbags),
                               ("mcap's make_reader + deserialize_cdr", with_mcap)):
        print(f'    {name:38s} {seconds_read:7.3f} s  {n / seconds_read:10.0f} samples/s')
    verdict = 'meets' if rate >= TARGET else 'misses'
    print(f'  {verdict} the target of {TARGET} samples/s')
    print(f'replay_speed: {rate:.0f} samples/s')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
