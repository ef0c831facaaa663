"""
Who may speak for a run (issue 22): its signed run_state and parameter_changes, its retunes.

The run key's signature (ros/run_key.py), the one retune rule and its guard on a node
(ros/runtime_changes.py: refused for the run, else every accepted change recorded,
the plant's timeouts and use_sim_time too), and the runner's flooded-topic line
(tools/run_watch.DropRates). In-process, no graph.
"""

from conftest import spin_until
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String
import yaml

from flexjoint_ros.nodes.plant_simulator import PlantSimulatorNode
from flexjoint_ros.ros import qos, run_key, runtime_changes, topics
from flexjoint_ros.tools.run_watch import DropRates


def test_a_signature_holds_only_for_its_key_and_its_text():
    key, other = (run_key.parse_key(run_key.new_key()) for _ in range(2))
    body = yaml.safe_dump({'state': 'finished', 'steps': 2000})
    signed = run_key.sign(body, key)
    assert signed.startswith(body) and yaml.safe_load(signed)['state'] == 'finished'
    assert run_key.is_signed(signed, key)
    assert not run_key.is_signed(signed, other)
    assert not run_key.is_signed(body, key)
    assert not run_key.is_signed(signed.replace('2000', '2001'), key)
    # no key (a node started by hand): nothing signed, everything taken, as before
    assert run_key.sign(body, None) == body and run_key.is_signed(body, None)
    with pytest.raises(ValueError, match='FLEXJOINT_RUN_KEY: must be 64 hex digits'):
        run_key.parse_key('abc')


@pytest.mark.parametrize('discovery, no_retune, allow_retune, certs, refused', [
    ('localhost', False, False, False, ''),
    ('localhost', True, False, False, '--no-retune'),
    ('subnet', False, False, False, '--discovery subnet'),
    ('subnet', False, True, False, ''),
    ('subnet', True, False, False, '--no-retune'),
    ('localhost', False, False, True, '(--certs)'),    # a split over hosts on TLS
    ('localhost', False, True, True, ''),
])
def test_retunes_are_off_on_a_run_reachable_from_the_network(discovery, no_retune,
                                                             allow_retune, certs, refused):
    reason = runtime_changes.refusal(discovery, no_retune, allow_retune, certs)
    assert (refused in reason) if refused else reason == ''


def plant(make_node):
    return make_node(PlantSimulatorNode, 'wait_for_nodes:=[]',
                     'expected_subscribers:=[plant/joint_states=9, plant/motor_states=9]')


def test_a_run_without_retunes_refuses_every_change(make_node, monkeypatch):
    monkeypatch.setenv(runtime_changes.ENV, 'runtime parameter changes are off for this run')
    node = plant(make_node)     # make_node guards it, as ros.spin.main_for does
    for name, value in (('reply_timeout_s', 9.0), ('use_sim_time', True)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason.endswith('off for this run')
    assert node.reply_timeout_s != 9.0 and node.get_parameter('use_sim_time').value is False


def test_every_accepted_change_is_recorded_with_its_node(make_node, probe, executor,
                                                         monkeypatch):
    """The plant's timeouts and use_sim_time were never recorded (issue 22): now signed."""
    key = run_key.new_key()
    monkeypatch.setenv(run_key.ENV, key)
    node = plant(make_node)     # make_node guards it, as ros.spin.main_for does
    changes = probe.inbox(String, topics.PARAMETER_CHANGES, qos.PARAMETER_CHANGES)
    assert node.set_parameters([Parameter('reply_timeout_s', value=9.0)])[0].successful
    assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
    assert spin_until(executor, lambda: len(changes) == 2)
    assert all(run_key.is_signed(m.data, run_key.parse_key(key)) for m in changes)
    docs = [yaml.safe_load(m.data) for m in changes]
    assert [(d['node'], d['applies_from_stamp_ns'], d['parameters']) for d in docs] == [
        ('plant_simulator', None, {'reply_timeout_s': 9.0}),
        ('plant_simulator', None, {'use_sim_time': True})]
    assert node.reply_timeout_s == 9.0


def test_the_flooded_topic_is_named_with_its_drop_rate():
    rates = DropRates('flexjoint_ros/')
    plant_status, observer_status = 'flexjoint_ros/plant_simulator', 'flexjoint_ros/observer'
    rates.update(plant_status, [('dropped_total', '10'),
                                ('dropped[process_force/wrench] malformed', '10')])
    rates.update('other_robot/plant_simulator', [('dropped[x] malformed', '99999')])
    rates.measure(0.0)
    assert rates.describe() == ''          # one report: no rate yet
    rates.update(plant_status, [('dropped[process_force/wrench] malformed', '13210')])
    rates.update(observer_status, [('dropped[motor_encoder/joint_states] future', '40')])
    rates.measure(2.0)
    assert rates.describe() == ('process_force/wrench flooded: 6600 dropped/s (malformed, '
                                'at /plant_simulator)')
    rates.measure(4.0)
    assert rates.describe() == ''          # the flood stopped
