"""
The tool-path correction in the axis controller node and through the graph.

The node against the core's correction and cascade, fed by a probe; a bad mode
refused by name at start and at runtime; the graph's bag with the correction on
equal to the core loop bit for bit, and run_info marking the truth bound.
"""

from dataclasses import replace
import math
from pathlib import Path

from conftest import node_cli_args, spin_for, spin_until
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from run_helpers import record, SINGLE_PROCESS
from test_node_parameter_errors import assert_fatal_line, run_node
from test_nodes import _controller_io, DT_NS, DT_S, MODEL, NAMES, SCENARIO
import yaml

from flexjoint_ros.core.controller import CascadeController, gains_from_bandwidths
from flexjoint_ros.core.correction import PathCorrection
from flexjoint_ros.core.metrics import tool_errors
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.core.timebase import ns_to_s
from flexjoint_ros.core.trajectory import joint_reference
from flexjoint_ros.param_files import config_dir
from flexjoint_ros.ros import qos, topics
from flexjoint_ros.ros.convert import joint_state, stamp_to_ns, wrench
from flexjoint_ros.tools.analysis import windows_of
from flexjoint_ros.tools.bagdata import history_of, run_info, scenario_of

FIELDS = ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force', 'q_ref',
          'qd_ref', 'est_q', 'est_qd', 'est_force')


@pytest.mark.parametrize('mode, topic', [('estimated', topics.ESTIMATED_WRENCH),
                                         ('truth', topics.PROCESS_WRENCH)])
def test_controller_waits_for_the_force_of_the_step_and_corrects_like_the_core(
        make_node, probe, executor, mode, topic):
    forces = probe.publisher(WrenchStamped, topic, qos.DEEP)
    node, measurements, torques, _ = _controller_io(make_node, probe, executor,
                                                    f'correction.mode:={mode}')
    robot = SCENARIO.robot
    core = CascadeController(gains_from_bandwidths(SCENARIO.controller, robot),
                             robot.gear_ratios, robot.torque_constants_nm_per_v)
    correction = PathCorrection(replace(SCENARIO.correction, mode=mode), MODEL,
                                SCENARIO.path)
    for k in range(5):
        t_s = ns_to_s(k * DT_NS)
        q_ref, _ = joint_reference(MODEL, SCENARIO.path, t_s)
        q_m, qd_m = (q_ref[0] + 2e-4, q_ref[1] - 1e-4), (0.01, -0.02)
        force = (-20.0 - k, 55.0 + 2 * k)
        measurements.publish(joint_state(k * DT_NS, NAMES, q_m, qd_m, (0.0, 0.0)))
        spin_for(executor, 0.15)
        assert len(torques) == k, f'step {k} answered before its force'
        forces.publish(wrench(k * DT_NS, force, 'tool0'))
        assert spin_until(executor, lambda: len(torques) == k + 1), f'no torque for {k}'
        q_mref, qd_mref, q_ref, qd_ref = correction.references(t_s, force, DT_S)
        msg = torques[-1]
        assert stamp_to_ns(msg.header.stamp) == k * DT_NS
        assert tuple(msg.effort) == core.step(q_mref, qd_mref, q_m, qd_m, DT_S)
        # the message carries the link references, as without the correction
        assert tuple(msg.position) == q_ref and tuple(msg.velocity) == qd_ref
    assert q_mref != q_ref, 'the correction moved the motor reference'


def test_a_bad_correction_at_runtime_is_refused_and_a_good_one_taken(
        make_node, probe, executor):
    node, _, _, _ = _controller_io(make_node, probe, executor)
    result = node.set_parameters([Parameter('correction.mode', value='estimate')])[0]
    assert not result.successful and 'mode' in result.reason
    result = node.set_parameters([Parameter('correction.force_filter_rad_s', value=-5.0)])[0]
    assert not result.successful and 'force_filter_rad_s' in result.reason
    assert node.correction.params.mode == 'none'
    result = node.set_parameters([Parameter('correction.mode', value='estimated')])[0]
    assert result.successful, result.reason
    assert node.correction.params.mode == 'estimated'
    # the speed feedforward, switched in motion, would step the rotor-speed reference
    result = node.set_parameters([Parameter('controller.speed_feedforward', value=True)])[0]
    assert not result.successful and 'start only' in result.reason
    assert node.controller.speed_feedforward is False


@pytest.mark.parametrize('override, words', [
    ('correction.mode:=estimate', ("'correction'", 'mode')),
    ('correction.blend_s:=0.0', ("'correction'", 'blend_s')),
    ('damping.mode:=observer', ("'damping'", 'mode')),
    ('damping.link_damping_nms_per_rad:=[150.0]', ("'damping'", 'link_damping_nms_per_rad')),
    ('computation_delay_steps:=2', ('computation_delay_steps', 'Max: 1')),
])
def test_a_bad_correction_stops_the_controller_naming_it(override, words):
    result = run_node('axis_controller', node_cli_args('axis_controller', override))
    assert_fatal_line(result, *words)


def actuator_scenario(tmp_path, damping: str, speed_feedforward: bool = False) -> Path:
    """
    Write the paper's scenario with the damping ``damping`` and the real actuator.

    Delay 1, a 10 V amplifier and a 2 kHz current loop (under ``/**``: the plant and
    the observer both read it), and the controller's speed feedforward if asked.
    """
    doc = yaml.safe_load((config_dir() / 'scenario_paper.yaml').read_text(encoding='utf-8'))
    doc['/**']['ros__parameters']['current_loop_bandwidth_rad_s'] = 2.0 * math.pi * 2000.0
    doc['/**/axis_controller'] = {'ros__parameters': {
        'damping': {'mode': damping}, 'computation_delay_steps': 1,
        'controller': {'voltage_limit_v': [10.0, 10.0],
                       'speed_feedforward': speed_feedforward}}}
    path = tmp_path / 'scenario_actuator.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


def test_the_hgo_estimate_on_the_encoder_alone_stops_the_controller_saying_why():
    """Issue 19, finding 3: refused at start in one line, as the commands refuse it."""
    result = run_node('axis_controller', node_cli_args(
        'axis_controller', 'correction.mode:=estimated',
        'correction.speed_source:=finite_difference'))
    assert_fatal_line(result, 'hgo on the encoder alone', 'worse than none')


@pytest.mark.graph
@pytest.mark.parametrize('mode, extra, damping, entry_bound_m, layout', [
    # one corrected run with every node its own process: the estimate crosses processes
    # on the critical path; the other modes run the same nodes in one process
    # (run_helpers.SINGLE_PROCESS: test_graph shows that both layouts record one bag)
    ('estimated', (), None, 1e-4, ()), ('truth', (), None, 1e-4, SINGLE_PROCESS),
    # issue 19: the Kalman filter's estimate through its own bandwidth (eq. C2, 35 rad/s),
    # which the runner tells the controller; its entry lags the force (docs/results.md)
    ('estimated', ('-p', 'method:=kalman'), None, 3e-4, SINGLE_PROCESS),
    # the damping and the real actuator (delay, limit, current loop); the truth-damped
    # case with the controller's speed feedforward too
    ('estimated', (), 'estimated', 1e-4, SINGLE_PROCESS),
    ('truth', (), 'truth', 1e-4, SINGLE_PROCESS)],
    ids=['estimated', 'truth', 'kalman', 'damped-estimated', 'damped-truth-feedforward'])
def test_the_corrected_graph_records_the_core_loop_bit_for_bit(tmp_path, mode, extra, damping,
                                                              entry_bound_m, layout):
    """With the correction on, the observer (or the force model) is on the critical path."""
    if damping:
        extra = (str(actuator_scenario(tmp_path, damping, damping == 'truth')),) + extra
    bag, result = record(tmp_path / 'bag', 0.62, '--correction', mode, *extra, *layout)
    history = history_of(bag)
    scenario = scenario_of(bag)
    assert scenario.correction.mode == mode
    if damping:
        assert scenario.damping.mode == damping and scenario.computation_delay_steps == 1
        assert scenario.current_loop_bandwidth_rad_s > 0.0
        assert scenario.controller.voltage_limit_v == (10.0, 10.0)
        assert scenario.controller.speed_feedforward == (damping == 'truth')
    if '-p' in extra:
        assert scenario.observer.method == 'kalman'
        assert run_info(bag)['node_parameters']['axis_controller'][
            'correction.estimator'] == 'kalman'
    core = simulate(scenario)
    for field in FIELDS:
        assert np.array_equal(getattr(history, field), getattr(core, field)), field
    note = run_info(bag)['correction']
    assert note['mode'] == mode
    assert ('upper_bound' in note) == (mode == 'truth')
    # and it corrects: at the entry the tool stays within 1e-4 m of the path, where the
    # paper's loop lags by the joint deflection, 6.9e-4 m
    along, across = tool_errors(MODEL, history.state[:, :2], scenario.path, history.t_s)
    entry = windows_of(scenario, history.t_s)['entry']
    m = (history.t_s >= entry[0]) & (history.t_s <= entry[1])
    assert np.abs(along[m]).max() < entry_bound_m and np.abs(across[m]).max() < entry_bound_m
    assert f'correction {mode}' in result.stdout
