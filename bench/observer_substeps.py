"""
Benchmark: what one observer substep costs, and the substeps cap's time per step.

observer.substeps is capped where more substeps change the estimate by rounding only
(core/bounds.substeps_limit, issue 22); this prints, per estimator, the cost of one
step at substeps 1 and at 8 (fastest of three runs of 2000 steps each), the cost per
substep from their difference, the cap at the default tuning and its time per control
step. Last line: ``observer_substep_cost: value us`` (hgo), core/bounds.SUBSTEP_COST_US.
"""

from dataclasses import replace
import sys
import time

from flexjoint_ros.core.bounds import substeps_limit
from flexjoint_ros.core.kalman import make_observer
from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.robot import RobotModel, RobotParams

DT_S = 1e-4
STEPS = 2000


def step_cost_us(params: ObserverParams, model: RobotModel) -> float:
    """Return the fastest of three runs' wall time per observer step, us."""
    best = float('inf')
    for _ in range(3):
        observer = make_observer(params, model)
        observer.reset((0.0, 0.5), (0.0, 0.0))
        start = time.perf_counter()
        for k in range(STEPS):
            observer.step((1e-6 * k, 0.5), (1e-2, 0.0), (0.01, -0.01), DT_S)
        best = min(best, (time.perf_counter() - start) / STEPS)
    return best * 1e6


def main() -> int:
    model = RobotModel(RobotParams())
    per_substep = {}
    for method in ('hgo', 'kalman'):
        params = replace(ObserverParams(), method=method)
        one = step_cost_us(params, model)
        eight = step_cost_us(replace(params, substeps=8), model)
        per_substep[method] = (eight - one) / 7.0
        cap, fastest = substeps_limit(params, model, DT_S)
        print(f'{method}: {one:.0f} us/step at substeps 1, {eight:.0f} at 8: '
              f'{per_substep[method]:.1f} us per substep; cap {cap} (fastest mode '
              f'{fastest:.0f} rad/s) costs about {one + (cap - 1) * per_substep[method]:.0f} '
              'us/step', file=sys.stderr)
    print(f"observer_substep_cost: {per_substep['hgo']:.1f} us")
    return 0


if __name__ == '__main__':
    sys.exit(main())
