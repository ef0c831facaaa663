"""
Benchmark: minutes of lockstep running with the injector publishing into it.

Usage: ``bench/soak.py [--minutes M] [--rate-hz R] [--steps-per-s S] [--keep]``.

Runs ``flexjoint run --no-report`` with the injector of ``test/ros/injector.py`` at R
messages a second (default 100: random kinds on random topics, malformed or with
stamps no reader can expect) for about M minutes of wall time (default 10): one run
sized from the expected rate S (default 700 steps/s; a slower graph makes it longer),
more back to back if time is left. Every ~10 s of stepping it samples the resident
memory (VmRSS) of every process of the graph, and it follows the plant's step from
``/plant/motor_states`` and ``/clock``. It reports:

- memory per process, sampled while the graph steps: first sample, largest, last,
  growth (last - first; goal < 50 MB);
- steps/s per minute of each run (goal: steady);
- lost samples: per-step topics and ``/clock`` short of one message per step in the
  bag (goal 0; of a failed run, per step the plant was seen to publish);
- drops: injected per topic against the bag's run summary and the recorder's last
  ``/diagnostics``.

The figure on the last line is ``soak_lost_samples: N samples``.
"""

import argparse
import math
import os
from pathlib import Path
import random
import shutil
import sys
import tempfile
import time

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'test' / 'ros'), str(REPO)]

import injector  # noqa: E402

from flexjoint_ros.bag import reader  # noqa: E402
from flexjoint_ros.ros import topics  # noqa: E402

SAMPLE_S = 10.0
STARTUP_S = 8.0           # start-up and drain of one run, wall
SUMMARY_KEY = 'flexjoint_ros.run_summary'
RECORDER_STATUS = 'flexjoint_ros/bag_recorder'
STEPPED = tuple('/' + t for t in topics.PER_STEP) + (injector.CLOCK_TOPIC,)


def _ppid(pid: str) -> int:
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
            return int(stream.read().rsplit(')', 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return -1


def _name(pid: int) -> str:
    try:
        args = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return '?'
    for i, arg in enumerate(args):
        if arg == b'-m' and i + 1 < len(args):
            return args[i + 1].decode().rsplit('.', 1)[-1].replace('cli', 'runner')
    return Path(args[0].decode() or '?').name


def vm_rss_mb(pid: int):
    """Return the resident memory of ``pid`` in MB, or None when it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def graph_processes(runner_pid: int) -> dict:
    """Return {name: pid} of the runner and its children (the graph's nodes)."""
    out = {'runner': runner_pid}
    for entry in os.listdir('/proc'):
        if entry.isdigit() and _ppid(entry) == runner_pid:
            out[_name(int(entry))] = int(entry)
    return out


class Sampler:
    """Memory of every graph process and the plant's step, every ``SAMPLE_S``."""

    def __init__(self):
        self.rss = {}          # name -> [(t, MB)]
        self.steps = []        # (t, step)
        self.started = time.monotonic()

    def __call__(self, proc, node) -> None:
        if node.latest < 0:
            return     # not stepping yet: the processes are still importing and matching
        now = time.monotonic() - self.started
        for name, pid in graph_processes(proc.pid).items():
            mb = vm_rss_mb(pid)
            if mb is not None:
                self.rss.setdefault(name, []).append((now, mb))
        mb = vm_rss_mb(os.getpid())
        self.rss.setdefault('injector (this process)', []).append((now, mb))
        self.steps.append((now, node.latest))


def per_minute_rates(step_times: list) -> list:
    """Steps/s in each whole minute of (monotonic t, step) samples (0.5 s apart)."""
    if len(step_times) < 2:
        return []
    t0 = step_times[0][0]
    rates = []
    minute = 0
    while True:
        lo = [s for s in step_times if s[0] >= t0 + 60 * minute]
        hi = [s for s in step_times if s[0] <= t0 + 60 * (minute + 1)]
        if not lo or not hi or hi[-1][0] - lo[0][0] < 10:
            break
        rates.append((hi[-1][1] - lo[0][1]) / (hi[-1][0] - lo[0][0]))
        if hi[-1] == step_times[-1]:
            break
        minute += 1
    return rates


def check_bag(bag: Path, n_steps: int) -> tuple:
    """
    Return (lost samples, per-topic shortfall, run summary) of a run's bag.

    ``n_steps``: the steps the run should hold (of a failed run: those the plant was
    seen to publish).
    """
    try:
        counts = reader.topic_counts(bag)
        summary = yaml.safe_load(reader.custom_data(bag).get(SUMMARY_KEY, 'null')) or {}
    except reader.BagError as error:
        print(f'  bag unreadable: {error}', file=sys.stderr)
        return n_steps * len(STEPPED), {}, {}
    short = {}
    for topic in STEPPED:
        want = math.ceil(n_steps / 10) if topic == injector.CLOCK_TOPIC else n_steps
        if counts.get(topic, 0) != want:
            short[topic] = want - counts.get(topic, 0)
    return sum(max(0, v) for v in short.values()), short, summary


def one_run(work: Path, index: int, duration_s: float, rate_hz: float, rng) -> dict:
    bag = work / f'soak{index}'
    n_steps = int(round(duration_s / 1e-4)) + 1
    sampler = Sampler()
    expected_wall = n_steps / 500.0 + 60.0
    outcome = injector.run_with_injector(
        bag, duration_s, rate_hz=rate_hz,
        source=(lambda: injector.random_injection(rng)) if rate_hz > 0 else None,
        timeout_s=max(300.0, 3 * expected_wall), every=sampler, every_s=SAMPLE_S)
    node = outcome.injector
    completed = n_steps if outcome.returncode == 0 else node.latest + 1
    lost, short, summary = check_bag(bag, completed)
    (work / f'soak{index}.log').write_text(outcome.output)
    return {'bag': bag, 'n_steps': n_steps, 'completed': completed, 'outcome': outcome,
            'sampler': sampler,
            'lost': lost, 'short': short, 'summary': summary,
            'rates': per_minute_rates(node.step_times), 'injected': node.injected,
            'diagnostics': node.diagnostics.get(RECORDER_STATUS, {})}


def report(run: dict) -> None:
    outcome, node = run['outcome'], run['outcome'].injector
    wall = outcome.wall_s
    print(f'run {run["bag"].name}: exit {outcome.returncode}, {run["completed"]} of '
          f'{run["n_steps"]} steps, {wall:.0f} s wall, {run["completed"] / wall:.0f} steps/s '
          'overall')
    print(f'  {"process":<26} {"first MB":>9} {"max MB":>9} {"last MB":>9} {"growth MB":>10}')
    for name, samples in sorted(run['sampler'].rss.items()):
        values = [mb for _, mb in samples if mb is not None]
        if values:
            print(f'  {name:<26} {values[0]:9.1f} {max(values):9.1f} {values[-1]:9.1f} '
                  f'{values[-1] - values[0]:10.1f}')
    for name, samples in sorted(run['sampler'].rss.items()):
        values = [(t, mb) for t, mb in samples if mb is not None]
        if values and values[-1][1] - values[0][1] > 10.0:
            print(f'  {name} over time (s: MB): '
                  + ', '.join(f'{t:.0f}: {mb:.0f}' for t, mb in values))
    rates = ', '.join(f'{r:.0f}' for r in run['rates']) or 'n/a (under a minute)'
    print(f'  steps/s per minute: {rates}')
    dropped = {'/' + t.lstrip('/'): sum(c.values())
               for t, c in (run['summary'].get('dropped') or {}).items()}
    print(f'  {"topic":<32} {"injected":>9} {"summary":>9} {"/diag":>7}')
    diag = {}
    for key, value in run['diagnostics'].items():
        if key.startswith('dropped['):
            topic = '/' + key[len('dropped['):key.index(']')].lstrip('/')
            diag[topic] = diag.get(topic, 0) + int(value)
    for topic in injector.TOPICS:
        print(f'  {topic:<32} {node.count(topic):9d} {dropped.get(topic, 0):9d} '
              f'{diag.get(topic, 0):7d}')
    total = sum(node.count(t) for t in injector.TOPICS)
    print(f'  total injected {total}, in the run summary {sum(dropped.values())}, on '
          f'/diagnostics {run["diagnostics"].get("dropped_total", "?")}; summary complete '
          f'{run["summary"].get("complete")}, duplicates {run["summary"].get("duplicates")}')
    print(f'  lost samples {run["lost"]}' + (f' ({run["short"]})' if run['short'] else ''))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--rate-hz', type=float, default=100.0)
    parser.add_argument('--steps-per-s', type=float, default=700.0,
                        help='expected graph rate, to size the first run (a loaded '
                        '2-core machine: 520-630)')
    parser.add_argument('--keep', action='store_true', help='keep the bags')
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix='soak_'))
    rng = random.Random(8)
    started = time.monotonic()
    rate = args.steps_per_s
    runs = []
    try:
        while True:
            left = args.minutes * 60.0 - (time.monotonic() - started)
            if left < 30.0 and runs or left < 10.0:
                break
            steps = max(2000, int(rate * max(1.0, left - STARTUP_S)))
            run = one_run(work, len(runs), round(steps * 1e-4, 4), args.rate_hz, rng)
            runs.append(run)
            report(run)
            if run['outcome'].returncode != 0:
                print('  run failed: ' + run['outcome'].output.strip().splitlines()[-1])
            rate = max(100.0, run['completed'] / max(1.0, run['outcome'].wall_s - STARTUP_S))
            if not args.keep:
                shutil.rmtree(run['bag'], ignore_errors=True)
    finally:
        if not args.keep:
            for path in work.glob('soak*'):
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
    print(f'logs in {work}')
    print(f'soak_lost_samples: {sum(r["lost"] for r in runs)} samples')
    return 0


if __name__ == '__main__':
    sys.exit(main())
