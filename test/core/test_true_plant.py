"""
A true plant apart from the model (issue 21, part 1): Scenario.plant_robot in the core loop.

The plant integrates the true robot, the controller and the observer keep the model:
checked by re-integrating the recorded torques and forces through the plant alone
(eqs. 2-4) and by re-running the observer alone on the recorded measurements.
"""

from dataclasses import replace

import numpy as np
import pytest

from flexjoint_ros.core import linearization as lin, model_error
from flexjoint_ros.core.plant import step as plant_step
from flexjoint_ros.core.robot import RobotModel, RobotParams
from flexjoint_ros.core.scenario import Scenario
from flexjoint_ros.core.simulation import ClosedLoop, observe_measurements, simulate
from flexjoint_ros.param_files import load_scenario

DURATION_S = 0.03
TRUTH = """/**:
  ros__parameters:
    robot:
      joint_stiffness_nm_per_rad: [3.303e+4, 8.01e+3]
"""


@pytest.fixture(scope='module')
def truth_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('truth') / 'truth.yaml'
    path.write_text(TRUTH, encoding='utf-8')
    return path


def test_the_plant_robot_defaults_to_the_model():
    robot = model_error.assumed_robot(RobotParams(), {'stiffness': 0.1})
    assert Scenario(robot=robot).plant_robot is robot
    scenario = load_scenario(overrides={'duration_s': DURATION_S})
    assert scenario.plant_robot == scenario.robot
    # one model object: the loop without a true robot is today's, operation for operation
    loop = ClosedLoop(scenario)
    assert loop.plant_model is loop.model


def test_the_plant_integrates_the_true_robot_and_the_observer_keeps_the_model(truth_file):
    scenario = load_scenario(overrides={'duration_s': DURATION_S},
                             robots=(None, truth_file))
    assert scenario.plant_robot.joint_stiffness_nm_per_rad == (3.303e4, 8.01e3)
    assert scenario.robot == scenario.observer_robot == RobotParams()
    history = simulate(scenario)
    nominal = simulate(replace(scenario, plant_robot=scenario.robot))
    # a 10 % stiffer model than the plant shows in 30 ms: the deflection differs
    assert np.abs(history.state[:, 4:6] - nominal.state[:, 4:6]).max() > 1e-10
    for robot, equal in ((scenario.plant_robot, True), (scenario.robot, False)):
        model = RobotModel(robot)
        x = history.state[0]
        same = True
        for k in range(len(history) - 1):
            x = plant_step(model, tuple(x), tuple(history.gamma_m[k]), tuple(history.force[k]),
                           1e-4, scenario.plant_substeps)
            same &= np.array_equal(np.asarray(x), history.state[k + 1])
        assert same == equal, robot
    q_hat, qd_hat, f_hat = observe_measurements(
        history.measured_q_m, history.measured_qd_m, history.gamma_m, scenario.observer,
        scenario.robot, 1e-4)
    assert np.array_equal(f_hat, history.est_force)
    assert np.array_equal(q_hat, history.est_q)


def test_the_derived_linearisation_holds_with_a_true_plant(truth_file):
    """The hand-derived one-step map takes the plant's robot where the code does (1e-6)."""
    scenario = load_scenario(overrides={'encoder_case': 'exact'}, robots=(None, truth_file))
    scenario = replace(scenario, correction=replace(scenario.correction, mode='truth'))
    loop = ClosedLoop(scenario)
    for _ in range(50):
        loop.step()
    analytic = lin.analytic_loop_matrix(loop)
    numerical = lin.numerical_loop_matrix(loop)[:lin.BASE_SIZE, :lin.BASE_SIZE]
    assert np.abs(analytic - numerical).max() <= 1e-6 * np.abs(numerical).max()
    # with the model's K in the plant's rows it would miss by far more than the tolerance
    loop.plant_model = loop.model
    assert np.abs(lin.analytic_loop_matrix(loop) - numerical).max() > \
        100 * 1e-6 * np.abs(numerical).max()
