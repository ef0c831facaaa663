"""The identification run's references (core/excitation.py): rates, lines, refusals."""

from dataclasses import replace

import numpy as np
import pytest

from flexjoint_ros.core.excitation import Excitation, ExcitationParams, line_harmonics
from flexjoint_ros.param_files import load_scenario

PARAMS = ExcitationParams(enabled=True)


def test_the_rate_is_the_derivative_of_the_reference_everywhere():
    excitation = Excitation(PARAMS)
    h = 1e-7
    for t in np.linspace(1e-6, PARAMS.duration_s - 1e-3, 397):
        (q_a, _), (q_b, _) = excitation.reference(t - h), excitation.reference(t + h)
        _, qd = excitation.reference(t)
        fd = (np.array(q_b) - np.array(q_a)) / (2 * h)
        # central differences of a 150 Hz line: O(h^2 omega^3) ~ 1e-11 rad/s
        assert np.abs(fd - qd).max() < 1e-6 * (1.0 + np.abs(qd).max()), t


def test_the_reference_is_continuous_at_every_phase_boundary():
    excitation = Excitation(PARAMS)
    p = PARAMS
    for i in range(len(p.pose_q1_rad)):
        base = i * p.segment_s
        for t in (base + 1e-6 * (i == 0), base + p.move_s, base + p.move_s + p.period_s,
                  base + p.move_s + (p.periods + 1) * p.period_s, base + p.segment_s):
            before, after = excitation.reference(t - 1e-9), excitation.reference(t + 1e-9)
            assert np.allclose(before[0], after[0], atol=1e-9), t
            assert np.allclose(before[1], after[1], atol=1e-4), t


def test_lines_are_odd_distinct_and_dealt_to_the_axes_in_turn():
    axis1, axis2 = line_harmonics(PARAMS)
    assert len(axis1) == len(axis2) == PARAMS.lines_per_axis
    assert not set(axis1) & set(axis2)
    assert all(k % 2 == 1 for k in axis1 + axis2)
    merged = sorted(axis1 + axis2)
    assert list(axis1) == merged[0::2] and list(axis2) == merged[1::2]
    assert merged[0] / PARAMS.period_s >= PARAMS.band_hz[0]
    assert merged[-1] / PARAMS.period_s <= PARAMS.band_hz[1]


def test_the_identification_scenario_holds_three_elbow_angles_in_30_s():
    scenario = load_scenario('config/scenario_identify.yaml')
    assert scenario.excitation.enabled and scenario.process_model == 'none'
    assert len(set(scenario.excitation.pose_q2_rad)) >= 3
    assert scenario.run_duration_s <= 30.0


@pytest.mark.parametrize('change, words', [
    ({'pose_q1_rad': (0.0, 0.1)}, 'same number'),
    ({'pose_q2_rad': (0.6, 0.05, 2.2)}, 'sin q2'),
    ({'band_hz': (100.0, 10.0)}, 'ascending'),
    ({'lines_per_axis': 200}, 'odd harmonics'),
    ({'periods': 0}, 'periods'),
])
def test_bad_excitations_are_refused_naming_the_field(change, words):
    with pytest.raises(ValueError, match=words):
        replace(PARAMS, **change).validate()


def test_an_identification_run_needs_no_process_and_no_correction():
    scenario = load_scenario('config/scenario_identify.yaml')
    with pytest.raises(ValueError, match='process_model none'):
        replace(scenario, process_model='milling').validate()
