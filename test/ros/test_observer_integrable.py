"""
The nodes refuse, at start and at runtime, what would hang or destabilise them.

A gain RK4 cannot integrate, substeps past the rounding cap (core/bounds.py), and a
controller tuning whose closed loop is unstable.
"""

import pytest
from rclpy.parameter import Parameter

from flexjoint_ros.core.bounds import hgo_gain_limit, substeps_limit
from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.robot import RobotModel, RobotParams
from flexjoint_ros.nodes.axis_controller import AxisControllerNode
from flexjoint_ros.nodes.observer import ObserverNode
from flexjoint_ros.ros.parameters import ParameterError

LIMIT = hgo_gain_limit(1.0, 1, 1e-4)       # the node's control period, 0.1 ms
MODEL = RobotModel(RobotParams())


def test_a_gain_past_the_rk4_limit_is_refused_at_start(make_node):
    with pytest.raises(ParameterError, match=rf"'observer': a = 30000 .* a <= {LIMIT:.6g}"):
        make_node(ObserverNode, 'observer.a:=30000.0')
    node = make_node(ObserverNode, 'observer.a:=27000.0', 'observer.substeps:=1')
    # a runtime retune past it is refused with the same reason; within it, accepted
    result = node.set_parameters([Parameter('observer.a', value=3.0e4)])[0]
    assert not result.successful and f'a <= {LIMIT:.6g}' in result.reason
    assert node.core.params.a == 27000.0
    # with two substeps the limit doubles: the same a, set with them, is accepted
    assert node.set_parameters_atomically([Parameter('observer.substeps', value=2),
                                           Parameter('observer.a', value=3.0e4)]).successful
    assert node.core.params.a == 3.0e4 and node.core.params.substeps == 2


def test_substeps_past_their_cap_are_refused_at_start_and_at_runtime(make_node):
    """100000 substeps hung the observer (issue 22): past the rounding cap, refused."""
    cap, _ = substeps_limit(ObserverParams(), MODEL, 1e-4)
    with pytest.raises(ParameterError, match=rf'substeps = {cap + 1}: .* substeps <= {cap}'):
        make_node(ObserverNode, f'observer.substeps:={cap + 1}')
    node = make_node(ObserverNode)
    result = node.set_parameters([Parameter('observer.substeps', value=100000)])[0]
    assert not result.successful and f'substeps <= {cap}' in result.reason
    assert node.core.params.substeps == 1
    assert node.set_parameters([Parameter('observer.substeps', value=cap)])[0].successful


def test_damping_ratios_that_leave_the_loop_unstable_are_refused(make_node):
    """The radius from core/bounds.check_loop_stable: 0.05 diverged the plant (issue 22)."""
    with pytest.raises(ParameterError, match=r"'controller': the closed loop is unstable"):
        make_node(AxisControllerNode, 'controller.velocity_damping_ratio:=[0.05, 0.05]')
    node = make_node(AxisControllerNode)
    result = node.set_parameters([Parameter('controller.velocity_damping_ratio',
                                            value=[0.05, 0.05])])[0]
    assert not result.successful and 'spectral radius of 1.01106 > 1' in result.reason
    assert node.controller_params.velocity_damping_ratio == (0.8, 0.8)
    assert node.set_parameters([Parameter('controller.velocity_damping_ratio',
                                          value=[0.5, 0.5])])[0].successful
