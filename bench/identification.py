"""
Motor-side identification against plants that differ from Table 1 (issue 21, goals).

Eight true plants, each of the eight identified parameters (K, J_m, f_m, f_q per axis)
scaled by a factor in [0.7, 1.3]: drawn once with numpy.random.default_rng(21).uniform
and listed below (PLANTS), so the bench does not depend on the generator's future.
For each plant: config/scenario_identify.yaml through the in-process core loop (equal
to the graph's bag bit for bit: test/ros/test_identify_graph.py) with the plant's robot
as the true one and Table 1 as the model; core.identification from Table 1; then the
paper's milling pass with the estimated correction against the same true plant, with
Table 1 and with the identified robot as the model (the controller's and the
observer's), steady-cut tool error (worse of along and across, max).

Goals: K within 1 %, J_m within 2 %, f_q within 10 %, f_m within 25 % on every plant;
95 % intervals covering the truth on >= 90 % of the parameters; identify of the 27 s
run within 60 s; steady-cut tool error with the identified model <= 2e-5 m.

Writes identification.md / .json into ``--out`` (default bags/identification/), prints
the tables, last line ``identification_worst_k_error: value %``. Two worker processes;
about 4 min a plant on a quiet machine (27 s + 2 x 9.3 s of simulated time).

    .venv/bin/python bench/identification.py [--plants N] [--no-loop] [--out DIR]
"""

import os

# the fit's small expm calls: a BLAS thread pool per process thrashes on 2 busy cores
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import replace  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402

from flexjoint_ros.core import identification as ident  # noqa: E402
from flexjoint_ros.core.metrics import tool_errors  # noqa: E402
from flexjoint_ros.core.robot import RobotModel, RobotParams  # noqa: E402
from flexjoint_ros.core.simulation import simulate  # noqa: E402
from flexjoint_ros.param_files import config_dir, load_scenario  # noqa: E402
from flexjoint_ros.tools.analysis import windows_of  # noqa: E402

# factors on (K1, K2, Jm1, Jm2, fm1, fm2, fq1, fq2) of Table 1, default_rng(21).uniform(0.7, 1.3)
PLANTS = (
    (1.169, 1.064, 1.126, 0.753, 1.078, 1.288, 0.954, 0.767),
    (1.275, 1.106, 0.818, 1.103, 1.296, 0.826, 1.212, 1.119),
    (0.833, 0.811, 1.272, 0.904, 0.965, 1.094, 0.964, 0.700),
    (0.856, 0.983, 1.157, 1.064, 0.958, 0.815, 1.171, 0.812),
    (1.134, 0.998, 1.031, 0.930, 0.822, 0.802, 1.085, 0.866),
    (0.709, 0.816, 1.253, 1.127, 1.048, 0.941, 1.191, 0.858),
    (1.080, 0.707, 1.087, 1.284, 1.125, 0.746, 1.055, 0.890),
    (1.252, 0.711, 0.707, 0.758, 0.904, 1.229, 1.039, 1.097),
)
NAMES = ('K1', 'K2', 'Jm1', 'Jm2', 'fm1', 'fm2', 'fq1', 'fq2')
# relative error goals per parameter group (issue 21)
GOALS = {'K': 0.01, 'Jm': 0.02, 'fq': 0.10, 'fm': 0.25}
TOOL_GOAL_M = 2e-5
# the identification runs of the plants (q_m, gamma, state), reused by a later bench run
CACHE = Path('bags/identification/runs')


def goal_of(name: str) -> float:
    return GOALS[name[:-1]]


def true_robot(factors) -> RobotParams:
    return ident.with_parameters(RobotParams(), ident.parameter_vector(RobotParams())
                                 * np.asarray(factors))


def steady_tool_error(model: RobotParams, truth: RobotParams) -> float:
    """Worse of along/across max over the steady cut: the paper's pass, estimated correction."""
    scenario = load_scenario()
    scenario = replace(scenario, robot=model, observer_robot=model, plant_robot=truth,
                       correction=replace(scenario.correction, mode='estimated'))
    history = simulate(scenario)
    along, across = tool_errors(RobotModel(truth), history.state[:, :2], scenario.path,
                                history.t_s)
    t0, t1 = windows_of(scenario, history.t_s)['steady_cut']
    m = (history.t_s >= t0) & (history.t_s <= t1)
    return float(max(np.abs(along[m]).max(), np.abs(across[m]).max()))


def run_plant(index: int, with_loop: bool) -> dict:
    truth = true_robot(PLANTS[index])
    scenario = replace(load_scenario(config_dir() / 'scenario_identify.yaml'),
                       plant_robot=truth)
    cache = CACHE / f'plant_{index + 1}.npz'
    started = time.monotonic()
    if cache.is_file():
        # the run of this plant, kept: a change of the estimator reruns only the fit
        history = SimpleNamespace(**dict(np.load(cache)))
    else:
        run = simulate(scenario)
        history = SimpleNamespace(measured_q_m=run.measured_q_m, gamma_m=run.gamma_m,
                                  state=run.state)
        CACHE.mkdir(parents=True, exist_ok=True)
        np.savez(cache, **vars(history))
    sim_s = time.monotonic() - started
    started = time.monotonic()
    result = ident.identify(history.measured_q_m, history.gamma_m, scenario.control_period_s,
                            scenario.excitation, scenario.robot)
    identify_s = time.monotonic() - started
    record = {'plant': index + 1, 'factors': list(PLANTS[index]),
              'truth': ident.parameter_vector(truth).tolist(),
              'estimate': result.values.tolist(), 'ci95': result.ci95.tolist(),
              'fit': result.as_json()['fit'], 'identify_s': identify_s, 'simulate_s': sim_s,
              'torque_peak_nm': np.abs(history.gamma_m).max(axis=0).tolist(),
              'deflection_peak_rad': np.abs(history.state[:, 4:6]
                                            - history.state[:, 0:2]).max(axis=0).tolist()}
    if with_loop:
        # Table 1's loop does not depend on the fit: kept beside the run
        kept = CACHE / f'plant_{index + 1}_table1_tool.json'
        if not kept.is_file():
            kept.write_text(json.dumps(steady_tool_error(RobotParams(), truth)))
        record['tool_table1_m'] = json.loads(kept.read_text())
        record['tool_identified_m'] = steady_tool_error(result.robot, truth)
    print(f'  plant {index + 1}: simulate {sim_s:.0f} s, identify {identify_s:.1f} s',
          file=sys.stderr, flush=True)
    return record


def tables(records: list) -> str:
    lines = ['| plant | parameter | truth | estimate | error | 95 % interval | covered |',
             '|---|---|---|---|---|---|---|']
    for r in records:
        for i, name in enumerate(NAMES):
            truth, est = r['truth'][i], r['estimate'][i]
            lo, hi = r['ci95'][i]
            err = est / truth - 1.0
            mark = '' if abs(err) <= goal_of(name) else ' (over goal)'
            lines.append(f"| {r['plant']} | {name} | {truth:.5g} | {est:.5g} | "
                         f'{100 * err:+.3f} %{mark} | [{lo:.5g}, {hi:.5g}] | '
                         f"{'yes' if lo <= truth <= hi else 'no'} |")
    lines += ['', '| plant | identify s | torque peak N m | deflection peak rad | '
              'tool error, Table 1 model m | tool error, identified model m |',
              '|---|---|---|---|---|---|']
    for r in records:
        tp = ' / '.join(f'{v:.3g}' for v in r['torque_peak_nm'])
        dp = ' / '.join(f'{v:.3g}' for v in r['deflection_peak_rad'])
        t1 = f"{r['tool_table1_m']:.3g}" if 'tool_table1_m' in r else '-'
        ti = f"{r['tool_identified_m']:.3g}" if 'tool_identified_m' in r else '-'
        lines.append(f"| {r['plant']} | {r['identify_s']:.1f} | {tp} | {dp} | {t1} | {ti} |")
    return '\n'.join(lines)


def summary(records: list) -> dict:
    errors = np.array([[r['estimate'][i] / r['truth'][i] - 1.0 for i in range(8)]
                       for r in records])
    covered = np.array([[r['ci95'][i][0] <= r['truth'][i] <= r['ci95'][i][1]
                         for i in range(8)] for r in records])
    worst = {name: float(np.abs(errors[:, i]).max()) for i, name in enumerate(NAMES)}
    out = {'worst_relative_error': worst,
           'goals_met': {name: worst[name] <= goal_of(name) for name in NAMES},
           'coverage': float(covered.mean()),
           'identify_s_max': max(r['identify_s'] for r in records)}
    if all('tool_identified_m' in r for r in records):
        out['tool_identified_max_m'] = max(r['tool_identified_m'] for r in records)
        out['tool_table1_range_m'] = [min(r['tool_table1_m'] for r in records),
                                      max(r['tool_table1_m'] for r in records)]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--plants', type=int, default=len(PLANTS))
    parser.add_argument('--no-loop', action='store_true',
                        help='identification only, no corrected milling passes')
    parser.add_argument('--out', type=Path, default=Path('bags/identification'))
    args = parser.parse_args(argv)
    if not 1 <= args.plants <= len(PLANTS):
        print(f'--plants must be 1..{len(PLANTS)}, got {args.plants}', file=sys.stderr)
        return 2
    with ProcessPoolExecutor(max_workers=2) as pool:
        records = list(pool.map(run_plant, range(args.plants),
                                [not args.no_loop] * args.plants))
    text = tables(records)
    stats = summary(records)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'identification.md').write_text(text + '\n')
    (args.out / 'identification.json').write_text(json.dumps(
        {'records': records, 'summary': stats}, indent=1))
    print(text)
    print(json.dumps(stats, indent=1))
    worst_k = max(stats['worst_relative_error']['K1'], stats['worst_relative_error']['K2'])
    print(f'identification_worst_k_error: {100 * worst_k:.3f} %')
    return 0


if __name__ == '__main__':
    sys.exit(main())
