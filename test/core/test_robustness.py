"""
The loop on a model that is off the plant (issue 20, item 3): why it fails, and the design.

Independent checks: the frozen-time loop of the production code (finite differences, each
part on its own robot: the plant's Jacobian on the true one, the observer and the cascade
on the model) against what the runs do, and against the exact model, which is stable in
every combination here. Short runs only: a point of free motion (0.06 s) or of the cut.
"""

from dataclasses import replace
import pickle

import pytest

from flexjoint_ros.core import linearization as lin, model_error
from flexjoint_ros.core.observer import NonFiniteEstimateError
from flexjoint_ros.param_files import load_scenario

SCENARIO = load_scenario()
ENCODER_ALONE = replace(SCENARIO, encoder_case='quantized_fd_speed')
FREE = {'free': 600}      # free motion, 0.06 s
# the hgo's damped loop on J_m + 10 % is non-finite at step 683
AFTER_RUNAWAY = 1000
STEADY = {'steady cut 0.8 s': 8000}


def combination(scenario, method: str, correction: str = 'estimated', damping: str = 'none',
                **changes):
    return replace(scenario, observer=replace(scenario.observer, method=method),
                   correction=replace(scenario.correction, mode=correction, **changes),
                   damping=replace(scenario.damping, mode=damping)).validate()


def test_the_assumed_model_leaves_the_plant_true():
    off = model_error.on_assumed_model(SCENARIO, {'rotor_inertia': 0.2})
    assert off.plant_robot == SCENARIO.robot
    assert off.robot == off.observer_robot != SCENARIO.robot
    assert off.robot.motor_inertias_kg_m2 == pytest.approx(
        [1.2 * j for j in SCENARIO.robot.motor_inertias_kg_m2])
    assert model_error.on_assumed_model(SCENARIO, {}) is SCENARIO


def test_a_damping_that_runs_away_on_a_wrong_model_is_analysed_at_its_point():
    """
    The hgo's link speed on a rotor inertia 10 % high: the damped run is gone by 0.07 s.

    The analysis reaches its point on the nominal path (the correction and the damping
    fed by the truth on the way; before, the damping ran on the estimate and the point
    was never reached) and finds the growing mode there.
    """
    damped = replace(combination(SCENARIO, 'hgo', damping='estimated'), encoder_case='exact')
    wrong = model_error.on_assumed_model(damped, {'rotor_inertia': 0.1})
    runaway = lin.linearisable(wrong)
    with pytest.raises(NonFiniteEstimateError):
        for _ in range(AFTER_RUNAWAY):
            runaway.step()
    modes = lin.model_error_modes(damped, {'rotor_inertia': 0.1}, {'free': AFTER_RUNAWAY})
    assert modes['free']['radius'] > 1.0 and modes['free']['zeta'] < 0.0
    exact = lin.model_error_modes(damped, {}, {'free': AFTER_RUNAWAY})
    assert exact['free']['radius'] < 1.0


def test_the_kalman_damping_on_a_rotor_inertia_20_percent_low_is_unstable_in_free_motion():
    """
    The damping alone makes the loop grow: at axis 1's link mode, with C1 = 150 N m s/rad.

    Without the damping, and with the exact model, the same point is stable: the Kalman
    filter's link speed carries the J_m error at the joint mode, which (D1) feeds back.
    """
    damped = combination(ENCODER_ALONE, 'kalman', damping='estimated')
    wrong = lin.model_error_modes(damped, {'rotor_inertia': -0.2}, FREE)['free']
    assert wrong['radius'] > 1.0 and wrong['zeta'] < 0.0
    assert 250.0 < wrong['omega_rad_s'] < 500.0, wrong
    assert lin.model_error_modes(damped, {}, FREE)['free']['radius'] < 1.0
    axis_2_only = replace(damped, damping=replace(damped.damping,
                                                  link_damping_nms_per_rad=(0.0, 3.0)))
    assert lin.model_error_modes(axis_2_only, {'rotor_inertia': -0.2}, FREE)['free'][
        'radius'] < 1.0


@pytest.mark.parametrize('error', [-0.1, 0.1])
def test_the_hgo_correction_on_a_wrong_rotor_inertia_is_unstable_the_kalman_one_is_not(error):
    """
    A 10 % J_m error: the hgo's force reads Delta J_m N^2 (qdd_m + D K^-1 q_m'''') as load.

    Fed forward into the motor servo that term closes a loop whose gain grows with
    frequency up to the observer's bandwidth: the frozen-time loop grows (the run's
    7e-4 to 1e-3 m steady cut is its limit cycle, held by the observer's saturations), with
    no damping in it. The Kalman filter's force, which does not follow the joint modes, is
    stable at the same point with twice the error.
    """
    hgo = replace(combination(SCENARIO, 'hgo'), encoder_case='exact')
    wrong = lin.model_error_modes(hgo, {'rotor_inertia': error}, STEADY)['steady cut 0.8 s']
    assert wrong['radius'] > 1.0, wrong
    kalman = combination(ENCODER_ALONE, 'kalman')
    assert lin.model_error_modes(kalman, {'rotor_inertia': 2 * error}, STEADY)[
        'steady cut 0.8 s']['radius'] < 1.0


def test_the_kalman_force_filter_that_holds_a_stiffness_20_percent_low():
    """
    K 20 % low: the correction over-corrects by 1 / 0.8, and the loop through the cut grows.

    With today's 35 rad/s force filter (eq. C2) the cut's mode grows (the full pass:
    3.7e-3 m); at 27 rad/s it decays in the cut (the full pass: 2.0e-4 m), though the entry
    still has a growing frozen mode, which the pass crosses; 10 rad/s, the frozen-time
    design of bench/robust_design.py, makes the entry decay too. The exact model is
    stable at 35.
    """
    points = {'entry': 5400, 'cut': 8000}
    low = {'stiffness': -0.2}

    def modes(filter_rad_s, errors, only=None):
        scenario = combination(ENCODER_ALONE, 'kalman', kalman_force_filter_rad_s=filter_rad_s)
        return lin.model_error_modes(scenario, errors, only or points)

    today = modes(35.0, low)
    assert today['entry']['radius'] > 1.0 and today['cut']['radius'] > 1.0, today
    assert 100.0 < today['cut']['omega_rad_s'] < 250.0, today
    fast = modes(27.0, low)
    assert fast['cut']['radius'] < 1.0 < fast['entry']['radius'], fast
    assert modes(10.0, low, {'entry': 5400})['entry']['radius'] < 1.0
    assert all(m['radius'] < 1.0 for m in modes(35.0, {}).values())


def test_a_non_finite_estimate_crosses_a_process_boundary():
    """A worker that raises it sends it pickled: before, the pool died unpickling it."""
    error = NonFiniteEstimateError('kalman', 7449, 0.7449)
    back = pickle.loads(pickle.dumps(error))
    assert (type(back), str(back), back.method, back.step, back.t_s) == (
        NonFiniteEstimateError, str(error), 'kalman', 7449, 0.7449)
