"""
What the visualizer costs the lockstep and the bag (issue 18's goals: <= 3 % wall, <= 10 % bag).

Runs the paper's pass through the graph with and without the visualizer, alternating
(with, without, with, ...) so that the shared machine's load falls on both alike, and
compares the medians of the wall times; compares the bags' sizes (the .mcap files,
compressed as written) and decodes the last bag with Foxglove's readers
(tools/foxglove_decode). Usage: .venv/bin/python bench/visualizer_cost.py [--runs 3]
[--duration S]. Last line: ``visualizer_cost: W % wall, B % bag``.
"""

import argparse
import json
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]


def run(bag: Path, duration, visualizer: bool) -> float:
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--no-report', '--json']
    if duration:
        cmd += ['--duration', str(duration)]
    if not visualizer:
        cmd.append('--no-visualizer')
    started = time.monotonic()
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.monotonic() - started
    if result.returncode != 0:
        sys.exit(f'run failed ({result.returncode}): {result.stderr[-2000:]}')
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--runs', type=int, default=3, help='runs of each, alternating')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds (default: the whole pass)')
    args = parser.parse_args()
    walls = {True: [], False: []}
    sizes = {}
    with tempfile.TemporaryDirectory(prefix='visualizer_cost_') as tmp:
        for i in range(args.runs):
            for visualizer in (True, False):
                bag = Path(tmp) / f'{"with" if visualizer else "without"}_{i}'
                wall = run(bag, args.duration, visualizer)
                walls[visualizer].append(wall)
                sizes[visualizer] = sum(p.stat().st_size for p in bag.glob('*.mcap'))
                print(f'run {i + 1}/{args.runs} {"with" if visualizer else "without"} '
                      f'the visualizer: {wall:.1f} s wall, bag {sizes[visualizer] / 1e6:.2f} MB',
                      file=sys.stderr, flush=True)
        (last,) = list((Path(tmp) / f'with_{args.runs - 1}').glob('*.mcap'))
        decoded = subprocess.run(['node', 'decode.mjs', str(last)],
                                 cwd=REPO / 'tools' / 'foxglove_decode',
                                 capture_output=True, text=True)
    with_s, without_s = statistics.median(walls[True]), statistics.median(walls[False])
    wall_pct = 100.0 * (with_s / without_s - 1.0)
    bag_pct = 100.0 * (sizes[True] / sizes[False] - 1.0)
    print(f'wall time, median of {args.runs}: with {with_s:.1f} s, without {without_s:.1f} s '
          f'({wall_pct:+.1f} %, goal <= 3 %); all: with {walls[True]}, without {walls[False]}')
    print(f'bag: with {sizes[True] / 1e6:.2f} MB, without {sizes[False] / 1e6:.2f} MB '
          f'({bag_pct:+.1f} %, goal <= 10 %)')
    if decoded.returncode == 0:
        report = json.loads(decoded.stdout)
        total = sum(t['messages'] for t in report['topics'].values())
        print(f"Foxglove's readers decoded {total} of {total} messages, "
              f"{report['markers']['arrays']} MarkerArrays ({report['markers']['markers']} "
              'markers)')
    else:
        print(f"Foxglove's readers failed: {decoded.stdout[-500:]} {decoded.stderr[-500:]}")
    print(f'visualizer_cost: {wall_pct:.1f} % wall, {bag_pct:.1f} % bag')


if __name__ == '__main__':
    main()
