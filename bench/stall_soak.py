"""
Benchmark: whether the multi-process graph completes under load (docs/results.md, stalls).

Usage: ``bench/stall_soak.py [--runs N] [--duration S] [--hogs H] [--pairs]``.

Runs ``flexjoint run --duration S --no-report`` N times with H busy-loop processes
beside it (default 10 runs of 1.5 s, 15,001 steps each, with 3 hogs on this 2-core
machine), or with ``--pairs`` N rounds of two runs at once. A run counts as stalled
when it fails, and as resent when the plant had to publish a step again. The figure
on the last line is ``stalled_runs: X runs`` (of the N on the line before).
"""

import argparse
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parents[1]
HOG = 'while True: pass'


def run_once(bag: Path, duration_s: float) -> tuple:
    """Return (exit status, resends, last stderr line) of one graph run."""
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', str(duration_s), '--no-report', '--timeout', '600']
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False)
    resends = result.stderr.count('publishing it again')
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    return result.returncode, resends, (lines[-1] if lines else '')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--duration', type=float, default=1.5)
    parser.add_argument('--hogs', type=int, default=3)
    parser.add_argument('--pairs', action='store_true', help='two runs at once per round')
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix='stall_soak_'))
    hogs = [subprocess.Popen([sys.executable, '-c', HOG]) for _ in range(args.hogs)]
    stalled = resent = total = 0
    try:
        for i in range(args.runs):
            bags = [work / f'run{i}{tag}' for tag in (('a', 'b') if args.pairs else ('',))]
            with ThreadPoolExecutor(len(bags)) as pool:
                outcomes = list(pool.map(lambda bag: run_once(bag, args.duration), bags))
            for bag, (code, resends, last) in zip(bags, outcomes):
                total += 1
                stalled += code != 0
                resent += resends > 0
                verdict = 'ok' if code == 0 else f'FAILED ({last})'
                print(f'run {total}: {verdict}, {resends} resends', file=sys.stderr,
                      flush=True)
                shutil.rmtree(bag, ignore_errors=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        shutil.rmtree(work, ignore_errors=True)
    print(f'{total} runs, {resent} with a resend')
    print(f'stalled_runs: {stalled} runs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
