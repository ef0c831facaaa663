"""The observer node refuses, at start and at runtime, a gain RK4 cannot integrate."""

import pytest
from rclpy.parameter import Parameter

from flexjoint_ros.core.bounds import hgo_gain_limit
from flexjoint_ros.nodes.observer import ObserverNode
from flexjoint_ros.ros.parameters import ParameterError

LIMIT = hgo_gain_limit(1.0, 1, 1e-4)       # the node's control period, 0.1 ms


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
