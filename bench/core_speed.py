"""
Benchmark: wall seconds per simulated second of the in-process closed loop at 10 kHz.

Runs the paper scenario's first 2 s (ramp, first contact, cut) three times and
keeps the fastest; prints where the time goes (cProfile of one more run), then
the figure on the last line as ``core_speed: value s/s``. Target <= 0.25.
"""

import cProfile
import pstats
import sys
import time

from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario

SIM_S = 2.0


def main() -> int:
    scenario = load_scenario(overrides={'duration_s': SIM_S})
    best = float('inf')
    for _ in range(3):
        start = time.perf_counter()
        simulate(scenario)
        best = min(best, time.perf_counter() - start)
    profile = cProfile.Profile()
    profile.runcall(simulate, load_scenario(overrides={'duration_s': 0.5}))
    stats = pstats.Stats(profile, stream=sys.stderr)
    stats.sort_stats('tottime').print_stats(8)
    print(f'core_speed: {best / SIM_S:.3f} s/s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
