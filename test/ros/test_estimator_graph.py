"""
The Kalman filter in the node graph: the bag equals the core loop and replay, bit for bit.

One short run (300 steps, ``flexjoint run -p method:=kalman``): the observer node
builds its estimator from its parameters like the core loop does from the
scenario (kalman.make_observer), and replay with the recorded method and tuning
runs the same core again over the recorded measurements. The run's plant is a true
robot 10 % less stiff than the model (``--true-robot``, issue 21): the plant and
process nodes read it, the others keep the model, in the graph as in the core loop.
"""

from dataclasses import replace

import numpy as np
import pytest
from run_helpers import record

from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.tools.bagdata import history_of, run_info, scenario_of
from flexjoint_ros.tools.replay import replay

pytestmark = pytest.mark.graph

DURATION_S = 0.03
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
# Table 1's K - 10 %: the true robot the plant integrates (a key left out is the model's)
TRUE_STIFFNESS = [3.303e+4, 8.01e+3]


@pytest.fixture(scope='module')
def kalman_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('kalman')
    truth = tmp / 'truth.yaml'
    truth.write_text('/**:\n  ros__parameters:\n    robot:\n'
                     f'      joint_stiffness_nm_per_rad: {TRUE_STIFFNESS}\n', encoding='utf-8')
    bag, _ = record(tmp / 'bag', DURATION_S, '--true-robot', str(truth),
                    '-p', 'method:=kalman', '-p', 'kalman_force_psd_n2_s:=4.0')
    return bag


def test_graph_core_loop_and_replay_agree_bit_for_bit_with_the_kalman_filter(kalman_bag):
    params = run_info(kalman_bag)['node_parameters']['observer']
    assert params['observer.method'] == 'kalman'
    assert params['observer.kalman_force_psd_n2_s'] == 4.0
    history = history_of(kalman_bag)
    scenario = scenario_of(kalman_bag)
    assert scenario.observer.method == 'kalman'
    # both robots in run_info: the model everywhere but in the plant (and process)
    robots = run_info(kalman_bag)['robots']
    assert robots['plant']['robot']['joint_stiffness_nm_per_rad'] == TRUE_STIFFNESS
    assert RobotParams.from_dict(robots['model']['robot']) == scenario.robot
    assert scenario.plant_robot.joint_stiffness_nm_per_rad == tuple(TRUE_STIFFNESS)
    assert scenario.robot == scenario.observer_robot != scenario.plant_robot
    core = simulate(scenario)
    assert len(history) == len(core) == N_STEPS
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'est_q', 'est_qd', 'est_force'):
        ours, theirs = getattr(history, field), getattr(core, field)
        assert np.array_equal(ours, theirs), (
            f'{field}: max difference {np.abs(ours - theirs).max()}')
    # the filter moved its estimate (the hgo's would differ): a real kalman pass
    assert np.any(history.est_q != history.measured_q_m)
    result = replay(kalman_bag)
    assert result['tuning']['observer.method'] == 'kalman'
    _, q_hat, qd_hat, f_hat, _, _ = result['_estimates']
    assert np.array_equal(q_hat, history.est_q)
    assert np.array_equal(qd_hat, history.est_qd)
    assert np.array_equal(f_hat, history.est_force)
    # ... and it showed: the loop on a plant equal to the model moves otherwise
    nominal = simulate(replace(scenario, plant_robot=scenario.robot))
    assert np.abs(nominal.state[:, 4:6] - history.state[:, 4:6]).max() > 1e-10
    # replay's observer assumed the model: with the plant's stiffness it estimates otherwise
    stiff = replay(kalman_bag, {'robot.joint_stiffness_nm_per_rad': TRUE_STIFFNESS})
    assert not np.array_equal(stiff['_estimates'][3], history.est_force)
