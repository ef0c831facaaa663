"""
The plant's steady-clock timeouts: validated at start and at runtime, and really tunable.

``resend_after_s: -1`` once made a 0.3 s run take 112 s (a resend at every
watchdog tick), and a runtime change was acknowledged but never used.
"""

import os

from conftest import spin_until
from geometry_msgs.msg import WrenchStamped
import pytest
from rclpy.parameter import Parameter
from run_helpers import leased_domain_id
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.core.timeouts import BOUNDS
from flexjoint_ros.nodes.plant_simulator import PlantSimulatorNode
from flexjoint_ros.ros import qos, topics, transport
from flexjoint_ros.ros.parameters import ParameterError

os.environ['ROS_DOMAIN_ID'] = str(leased_domain_id())
transport.apply_to_this_process(transport.graph_environment())

BAD_VALUES = [('-1.0', 'must be >='), ('0.0', 'must be >='), ('.nan', 'finite'),
              ('1.0e9', 'must be <=')]


@pytest.mark.parametrize('name', sorted(BOUNDS))
@pytest.mark.parametrize('value, rule', BAD_VALUES)
def test_a_bad_timeout_stops_the_plant_naming_it(make_node, name, value, rule):
    with pytest.raises(ParameterError, match=f"'{name}'.*{rule}"):
        make_node(PlantSimulatorNode, f'{name}:={value}')


@pytest.mark.parametrize('name', sorted(BOUNDS))
def test_each_timeout_carries_its_range(make_node, name):
    node = make_node(PlantSimulatorNode)
    (descriptor,) = node.describe_parameters([name])
    assert not descriptor.read_only
    (span,) = descriptor.floating_point_range
    assert (span.from_value, span.to_value) == BOUNDS[name]


@pytest.mark.parametrize('name', sorted(BOUNDS))
@pytest.mark.parametrize('value', [-1.0, 0.0, float('nan'), float('inf'), 1.0e9])
def test_a_bad_runtime_timeout_is_refused_with_a_reason(make_node, name, value):
    node = make_node(PlantSimulatorNode)
    before = getattr(node, name)
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful
    assert name in result.reason or 'range' in result.reason, result.reason
    assert getattr(node, name) == before
    assert node.get_parameter(name).value == before


@pytest.mark.parametrize('name', sorted(BOUNDS))
def test_a_runtime_timeout_is_what_the_node_uses(make_node, name):
    node = make_node(PlantSimulatorNode)
    (result,) = node.set_parameters([Parameter(name, value=2.5)])
    assert result.successful, result.reason
    assert getattr(node, name) == 2.5


def test_a_shorter_start_timeout_set_at_runtime_ends_the_wait(make_node, probe, executor):
    # nobody answers: with the default (30 s) the plant would still be waiting
    states = probe.inbox(String, topics.RUN_STATE, qos.LATCHED)
    node = make_node(PlantSimulatorNode, "wait_for_nodes:=['encoder_quantizer']",
                     'expected_subscribers:=[]')
    (result,) = node.set_parameters([Parameter('start_timeout_s', value=0.3)])
    assert result.successful, result.reason
    assert spin_until(executor, lambda: node.exit_code is not None, timeout_s=5.0)
    assert node.exit_code == 1 and not node.started
    assert spin_until(executor, lambda: states)
    assert 'start timeout after 0.3 s' in yaml.safe_load(states[-1].data)['reason']


def test_a_shorter_reply_timeout_set_at_runtime_fails_the_step(make_node, probe, executor):
    states = probe.inbox(String, topics.RUN_STATE, qos.LATCHED)
    # publishers that never answer: the plant starts, then waits for step 0's replies
    probe.publisher(JointState, topics.MOTOR_TORQUE)
    probe.publisher(WrenchStamped, topics.PROCESS_WRENCH)
    node = make_node(PlantSimulatorNode, 'wait_for_nodes:=[]', 'expected_subscribers:=[]')
    assert spin_until(executor, lambda: node.started)
    (result,) = node.set_parameters([Parameter('reply_timeout_s', value=0.3)])
    assert result.successful, result.reason
    assert spin_until(executor, lambda: node.exit_code is not None, timeout_s=5.0)
    assert node.exit_code == 1
    assert spin_until(executor, lambda: any('failed' in m.data for m in states))
    reason = yaml.safe_load(states[-1].data)['reason']
    assert 'step 0 within 0.3 s' in reason, reason
