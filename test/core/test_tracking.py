"""
Tool tracking error: the static compliance of the joints explains it (docs/results.md).

The axis controllers hold the motor positions on the reference to a few um; the
link side then lags by the joint deflection K^-1 (J^T F + f_q qd). Mapped
through J, that predicts the tool error in the cut: the paper's 1e-6 m across
the path would need joints about 400 times stiffer than Table 1's.
"""

import numpy as np
import pytest

from flexjoint_ros.core import metrics
from flexjoint_ros.core.robot import jacobian_array, RobotModel
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario


@pytest.fixture(scope='module')
def run():
    scenario = load_scenario(overrides={'duration_s': 1.2})
    return scenario, simulate(scenario)


def test_tool_error_is_the_static_joint_deflection(run):
    scenario, history = run
    model = RobotModel(scenario.robot)
    t, x = history.t_s, history.state
    steady = (t > 0.75) & (t < 1.2)
    jac = jacobian_array(model, x[:, :2])
    stiffness = np.array([model.k1, model.k2])
    friction = np.array([model.fq1, model.fq2])
    joint_torque = np.einsum('nji,nj->ni', jac, history.force) + friction * x[:, 2:4]
    deflection = -joint_torque / stiffness + (x[:, 4:6] - history.q_ref)
    predicted = np.einsum('nij,nj->ni', jac, deflection)
    along, across = metrics.tool_errors(model, x[:, :2], scenario.path, t)
    ex, ey = scenario.path.line_direction
    pred_along = predicted[:, 0] * ex + predicted[:, 1] * ey
    pred_across = -predicted[:, 0] * ey + predicted[:, 1] * ex
    scale = np.abs(along[steady]).max()
    assert np.abs(along - pred_along)[steady].max() < 0.02 * scale
    assert np.abs(across - pred_across)[steady].max() < 0.02 * scale
    # the order of magnitude the physics allows, against the paper's 1e-4 / 1e-6
    assert 3e-4 < np.abs(along[steady]).max() < 1e-3
    assert np.abs(across[steady]).max() > 3e-5


def test_motor_side_tracks_the_reference_to_micrometres(run):
    scenario, history = run
    model = RobotModel(scenario.robot)
    t = history.t_s
    steady = (t > 0.75) & (t < 1.2)
    motor_err = history.state[:, 4:6] - history.q_ref
    tool = np.einsum('nij,nj->ni', jacobian_array(model, history.state[:, :2]), motor_err)
    assert np.abs(tool[steady]).max() < 1e-5
