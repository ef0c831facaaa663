"""
Benchmark: the real-time factor R that ``flexjoint run --rate R`` holds on this machine.

Usage: ``bench/rate_hold.py [SIM_S]`` (default 0.2 s of sim time a run, about a
minute in all). First an unpaced run gives the graph's own speed S (sim seconds
per wall second, from the plant's "all nodes ready" and "finished" log times);
then paced runs at R = 0.5 S, 0.75 S and 0.9 S. A rate is held when the run's
speed reaches 95 % of R. The last line is ``rate_hold: R x_real_time``, the
largest R held (0 if none was).
"""

import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parents[1]
HELD = 0.95
LOG_TIME = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[plant_simulator\]: (all nodes ready|finished)')


def speed(sim_s: float, rate: float, work: Path) -> float:
    """Run the graph (paced at ``rate`` if given); return its sim s per wall s."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    bag = work / f'rate_{rate or 0:g}'
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', str(sim_s), '--no-report']
    if rate:
        cmd += ['--rate', f'{rate:.6g}']
    result = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f'run failed: {result.stderr[-2000:]}')
    times = {m.group(2): float(m.group(1)) for m in LOG_TIME.finditer(result.stderr)}
    return sim_s / (times['finished'] - times['all nodes ready'])


def main() -> int:
    sim_s = float(sys.argv[1]) if len(sys.argv) > 1 else 0.2
    with tempfile.TemporaryDirectory(prefix='rate_hold_') as tmp:
        work = Path(tmp)
        own = speed(sim_s, None, work)
        print(f'unpaced: {own:.4f} x real time', file=sys.stderr, flush=True)
        held = 0.0
        for fraction in (0.5, 0.75, 0.9):
            rate = fraction * own
            got = speed(sim_s, rate, work)
            ok = got >= HELD * rate
            print(f'--rate {rate:.4f}: ran at {got:.4f} x real time '
                  f'({"held" if ok else "behind"})', file=sys.stderr, flush=True)
            if ok:
                held = max(held, rate)
    print(f'rate_hold: {held:.3g} x_real_time')
    return 0


if __name__ == '__main__':
    sys.exit(main())
