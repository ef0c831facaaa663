"""
The identification run (core/excitation.py) in the node graph equals the core loop, bit for bit.

A short run of two held poses with a fast odd multisine (0.2 s, the move between
the poses included): the axis controller builds its references and the plant its
first pose and length from the ``excitation.*`` parameters, as ClosedLoop does from
the scenario.
"""

import numpy as np
import pytest
from run_helpers import record

from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.tools.bagdata import history_of, scenario_of

DURATION_S = 0.2
SHORT_RUN = """/**:
  ros__parameters:
    scenario:
      name: identification_short
    excitation:
      enabled: true
      pose_q1_rad: [0.1, -0.2]
      pose_q2_rad: [0.8, 1.6]
      move_s: 0.02
      period_s: 0.02
      periods: 2
      band_hz: [40.0, 400.0]
      lines_per_axis: 2
      amplitude_rad: [1.0e-4, 1.5e-4]
      corner_hz: 100.0
/**/process_force:
  ros__parameters:
    process_model: none
"""


@pytest.fixture(scope='module')
def identify_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('identify')
    scenario = tmp / 'scenario_identify_short.yaml'
    scenario.write_text(SHORT_RUN, encoding='utf-8')
    bag, _ = record(tmp / 'bag', DURATION_S, str(scenario))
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
    assert np.allclose(history.q_ref[-1], (-0.2, 1.6), atol=1e-3)
    excited = history.q_ref[(history.t_s > 0.04) & (history.t_s < 0.08)] - (0.1, 0.8)
    assert (np.abs(excited).max(axis=0) > 1e-5).all()
