"""
The identification run (core/excitation.py) in the node graph equals the core loop, bit for bit.

A short run of two held poses with a fast odd multisine (0.42 s, the move between
the poses included): the axis controller builds its references and the plant its
first pose and length from the ``excitation.*`` parameters, as ClosedLoop does from
the scenario. ``flexjoint identify`` of that bag: its JSON and robot file; a bag of
the paper's run refused in one line.
"""

import json

from cli_helpers import cli
import numpy as np
import pytest
from run_helpers import record, SINGLE_PROCESS

from flexjoint_ros.core.identification import PARAMETERS
from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.robot_file import robot_over
from flexjoint_ros.tools.bagdata import history_of, scenario_of

DURATION_S = 0.42
SHORT_RUN = """/**:
  ros__parameters:
    scenario:
      name: identification_short
    excitation:
      enabled: true
      pose_q1_rad: [0.1, 0.101]
      pose_q2_rad: [0.8, 0.802]
      move_s: 0.05
      period_s: 0.04
      periods: 2
      band_hz: [20.0, 180.0]
      lines_per_axis: 2
      amplitude_rad: [1.0e-4, 1.5e-4]
      corner_hz: 20.0
/**/process_force:
  ros__parameters:
    process_model: none
"""


@pytest.fixture(scope='module')
def identify_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('identify')
    scenario = tmp / 'scenario_identify_short.yaml'
    scenario.write_text(SHORT_RUN, encoding='utf-8')
    bag, _ = record(tmp / 'bag', DURATION_S, str(scenario), *SINGLE_PROCESS)
    return bag


def test_graph_equals_core_loop_bit_for_bit_on_an_identification_run(identify_bag):
    scenario = scenario_of(identify_bag)
    assert scenario.excitation.enabled and scenario.process_model == 'none'
    history = history_of(identify_bag)
    core = simulate(scenario)
    assert len(history) == len(core) == int(round(DURATION_S / 1e-4)) + 1
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force'):
        ours, theirs = getattr(history, field), getattr(core, field)
        assert np.array_equal(ours, theirs), (
            f'{field}: max difference {np.abs(ours - theirs).max()}')
    # it held the first pose, moved to the second and excited both: a real identification run
    assert np.allclose(history.state[0, 0:2], (0.1, 0.8))
    assert np.allclose(history.q_ref[-1], (0.101, 0.802), atol=2e-4)
    excited = history.q_ref[(history.t_s > 0.09) & (history.t_s < 0.17)] - (0.1, 0.8)
    assert (np.abs(excited).max(axis=0) > 1e-5).all()


def test_identify_prints_json_and_writes_a_robot_file_the_model_option_takes(identify_bag,
                                                                            tmp_path):
    out = tmp_path / 'robot_id.yaml'
    result = cli('identify', str(identify_bag), '--out', str(out), '--json')
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert set(document) == {'parameters', 'poses', 'fit'}
    assert set(document['parameters']) == set(PARAMETERS)
    assert len(document['poses']) == 2
    robot = robot_over(RobotParams(), out)
    for name, entry in document['parameters'].items():
        assert list(getattr(robot, name)) == entry['value']
        for value, (lo, hi) in zip(entry['value'], entry['ci95']):
            assert 0.0 < lo <= value <= hi
    # the link data are the model's: only the identified keys moved
    assert robot.link_masses_kg == RobotParams().link_masses_kg


def test_identify_refuses_a_bag_that_is_no_identification_run(short_recorded_run, tmp_path):
    result = cli('identify', str(short_recorded_run[0]), '--out', str(tmp_path / 'x.yaml'))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'not an identification run' in lines[0], result.stderr
    assert not (tmp_path / 'x.yaml').exists()
