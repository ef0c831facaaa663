"""
The joint modes damped from the estimates, and the real actuator (issue 20).

Independent checks: the damping's zeta from the derived frozen-time linearisation,
which equals finite differences of one step of the production loop; the torque
limit and its anti-windup against the cascade's closed-form integrators under a
constant error; the computation delay against z^-1 (a replay of the recorded
measurements through a fresh controller); the current loop against the continuous
first-order response, its mean by quadrature. And each default changes nothing.
"""

import copy
from dataclasses import replace
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import cont2discrete

from flexjoint_ros.core import linearization as lin
from flexjoint_ros.core.controller import (
    CascadeController,
    ComputationDelay,
    ControllerParams,
    gains_from_bandwidths,
    torque_limits,
)
from flexjoint_ros.core.damping import DampingParams
from flexjoint_ros.core.plant import current_loop_step
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.simulation import ClosedLoop, simulate
from flexjoint_ros.core.trajectory import joint_reference
from flexjoint_ros.param_files import load_scenario

SCENARIO = load_scenario()
EXACT = replace(SCENARIO, encoder_case='exact')
ENTRY_STEP = 5400      # 0.54 s: the tool entering the stock (test_correction.py's entry)


def configured(scenario, correction='none', damping='none', **changes):
    return replace(scenario, correction=replace(scenario.correction, mode=correction),
                   damping=replace(scenario.damping, mode=damping), **changes).validate()


def least_damped_zeta(matrix: np.ndarray, dt_s: float) -> float:
    return lin.least_damped_mode(matrix, dt_s)['zeta']


@pytest.fixture(scope='module')
def entry_loops():
    """Return the exact-measurement loops at the entry: truth and estimated, damped or not."""
    out = {}
    for correction, damping in (('truth', 'none'), ('truth', 'truth'),
                                ('estimated', 'estimated')):
        loop = ClosedLoop(configured(EXACT, correction, damping))
        while loop.k < ENTRY_STEP:
            loop.step()
        out[correction, damping] = loop
    return out


def test_the_derived_damped_loop_is_the_production_loops_and_has_zeta_02(entry_loops):
    """(D1) in the derived one-step map equals finite differences; it lifts zeta to >= 0.2."""
    damped = entry_loops['truth', 'truth']
    analytic = lin.analytic_loop_matrix(damped)
    cols = lin.derived_columns(damped)
    numerical = lin.numerical_loop_matrix(damped)[np.ix_(cols, cols)]
    assert np.abs(analytic - numerical).max() <= 1e-6 * np.abs(numerical).max()
    dt_s = damped.dt_s
    zeta = least_damped_zeta(analytic, dt_s)
    assert zeta == pytest.approx(least_damped_zeta(numerical, dt_s), abs=1e-4)
    undamped = least_damped_zeta(lin.analytic_loop_matrix(entry_loops['truth', 'none']), dt_s)
    assert undamped < 0.1 and zeta >= 0.2, (undamped, zeta)
    assert lin.spectral_radius(analytic) < 1.0


def test_the_estimated_damping_gives_zeta_02_with_the_observer_in_the_loop(entry_loops):
    matrix = lin.numerical_loop_matrix(entry_loops['estimated', 'estimated'])
    assert least_damped_zeta(matrix, SCENARIO.control_period_s) >= 0.2
    assert lin.spectral_radius(matrix) < 1.0


def test_the_defaults_change_nothing():
    """Damping off, no limit, no delay, ideal current loop: today's loop, bit for bit."""
    base = simulate(SCENARIO, 600)
    off = replace(SCENARIO, damping=replace(SCENARIO.damping, link_damping_nms_per_rad=(1.0, 2.0)),
                  controller=replace(SCENARIO.controller, voltage_limit_v=(0.0, 0.0)))
    other = simulate(off, 600)
    assert np.array_equal(base.state, other.state)
    assert np.array_equal(base.gamma_m, other.gamma_m)


def _constant_error_controller(limit_nm: float):
    robot = SCENARIO.robot
    params = replace(SCENARIO.controller, voltage_limit_v=(limit_nm / 0.1099,) * 2)
    controller = CascadeController(gains_from_bandwidths(params, robot), robot.gear_ratios,
                                   robot.torque_constants_nm_per_v,
                                   torque_limits(params, robot) if limit_nm else (0.0, 0.0))
    return controller


def test_the_torque_limit_holds_both_integrators_where_the_closed_form_saturates():
    """
    A constant error e with the motor at rest: the integrators have closed forms.

    I_p,k = k e dt, I_v,k = k K_pp N e dt + K_ip e dt^2 k (k + 1) / 2, gamma_k = K_e K_i
    I_v,k (the I-P velocity loop at zero speed). The limited controller follows them
    until gamma first exceeds the limit, then holds both (anti-windup) at the values
    of the step before, while the torque stays at the limit.
    """
    dt, e, steps = 1e-4, 1e-5, 60
    g = gains_from_bandwidths(SCENARIO.controller, SCENARIO.robot)[0]
    n, ke = SCENARIO.robot.gear_ratios[0], SCENARIO.robot.torque_constants_nm_per_v[0]

    def closed_form(k):
        i_p = k * e * dt
        i_v = k * g.k_pp * n * e * dt + g.k_ip * e * dt * dt * k * (k + 1) / 2
        return i_p, i_v, ke * g.k_i * i_v

    limit = closed_form(40)[2]          # saturates at step 41 of 60
    limited = _constant_error_controller(limit)
    free = _constant_error_controller(0.0)
    for _ in range(steps):
        gamma = limited.step((e, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), dt)[0]
        free_gamma = free.step((e, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), dt)[0]
    assert gamma == limit
    i_p, i_v, _ = closed_form(40)
    assert limited.position_integral[0] == pytest.approx(i_p, rel=1e-12)
    assert limited.velocity_integral[0] == pytest.approx(i_v, rel=1e-12)
    i_p, i_v, unlimited = closed_form(steps)
    assert free.position_integral[0] == pytest.approx(i_p, rel=1e-12)
    assert free_gamma == pytest.approx(unlimited, rel=1e-12) and unlimited > 1.4 * limit
    # an error of the other sign is answered at once: the integrators did not wind up
    gamma = limited.step((-e, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), dt)[0]
    assert gamma < limit


def test_a_torque_limit_is_per_axis_ke_times_the_voltage():
    params = ControllerParams(voltage_limit_v=(10.0, 5.0))
    assert torque_limits(params, SCENARIO.robot) == pytest.approx((1.099, 0.5495))
    with pytest.raises(ValueError, match='voltage_limit_v'):
        ControllerParams(voltage_limit_v=(-1.0, 10.0)).validate()


def test_the_computation_delay_is_one_period_z_inverse():
    """Its torques are those a fresh controller computes from the measurements, one step late."""
    scenario = configured(SCENARIO, computation_delay_steps=1)
    history = simulate(scenario, 400)
    robot = scenario.robot
    controller = CascadeController(gains_from_bandwidths(scenario.controller, robot),
                                   robot.gear_ratios, robot.torque_constants_nm_per_v)
    computed = []
    for k in range(len(history)):
        q_ref, qd_ref = joint_reference(RobotModel(robot), scenario.path, history.t_s[k])
        computed.append(controller.step(q_ref, qd_ref, tuple(history.measured_q_m[k]),
                                        tuple(history.measured_qd_m[k]), 1e-4))
    computed = np.array(computed)
    assert np.array_equal(history.gamma_m[0], [0.0, 0.0])
    assert np.array_equal(history.gamma_m[1:], computed[:-1])
    delay = ComputationDelay(1)
    assert [delay.push((float(k), -float(k)))[0] for k in range(1, 4)] == [0.0, 1.0, 2.0]
    with pytest.raises(ValueError, match='computation_delay_steps'):
        ComputationDelay(2)


def test_the_current_loop_is_the_continuous_first_order_lag():
    """A unit step through w_c: state 1 - e^(-w_c t_k); each period's torque its mean."""
    w_c, dt = 2.0 * math.pi * 2000.0, 1e-4
    torque = (0.0, 0.0)
    for k in range(6):
        torque, mean = current_loop_step(w_c, torque, (1.0, -2.0), dt)
        t0, t1 = k * dt, (k + 1) * dt
        assert torque[0] == pytest.approx(1.0 - math.exp(-w_c * t1), rel=1e-12)
        assert torque[1] == pytest.approx(-2.0 * (1.0 - math.exp(-w_c * t1)), rel=1e-12)
        exact = quad(lambda t: 1.0 - math.exp(-w_c * t), t0, t1)[0] / dt
        assert mean[0] == pytest.approx(exact, rel=1e-10)
    # its transfer function: the zero-order-hold equivalent of w_c / (s + w_c)
    num, den, _ = cont2discrete(([w_c], [1.0, w_c]), dt, method='zoh')
    a = den[1] * -1.0
    assert np.ravel(num)[-1] == pytest.approx(1.0 - a, rel=1e-12)
    state, _ = current_loop_step(w_c, (0.3, 0.0), (0.0, 0.0), dt)
    assert state[0] == pytest.approx(0.3 * a, rel=1e-12)
    assert current_loop_step(0.0, (5.0, 5.0), (1.0, 2.0), dt) == ((1.0, 2.0), (1.0, 2.0))


def test_the_real_actuator_keeps_the_damped_loop_stable_at_the_entry(entry_loops):
    """Delay 1 and a 2 kHz current loop: still inside the unit circle, zeta above 0.1."""
    scenario = configured(EXACT, 'estimated', 'estimated', computation_delay_steps=1,
                          current_loop_bandwidth_rad_s=2.0 * math.pi * 2000.0)
    loop = ClosedLoop(scenario)
    while loop.k < ENTRY_STEP:
        loop.step()
    matrix = lin.numerical_loop_matrix(copy.deepcopy(loop))
    assert lin.spectral_radius(matrix) < 1.0
    assert least_damped_zeta(matrix, loop.dt_s) > 0.1


def test_the_speed_feedforward_moves_no_pole_behind_the_real_actuator():
    """
    The speed feedforward adds a known function of time: the loop's poles stay.

    It adds the link reference's speed, so the one-step map keeps its eigenvalues (to
    the small shift of the operating point). Fed the motor reference's speed instead,
    which holds the rate of the filtered force estimate, the radius moved from 0.99425
    to 0.99368 here, and with the 10 V limit the amplifier saturated (docs/decisions.md).
    """
    actuator = {'computation_delay_steps': 1,
                'current_loop_bandwidth_rad_s': 2.0 * math.pi * 2000.0}
    modes = []
    for feedforward in (False, True):
        scenario = configured(EXACT, 'estimated', 'estimated', **actuator, controller=replace(
            EXACT.controller, speed_feedforward=feedforward))
        loop = ClosedLoop(scenario)
        while loop.k < ENTRY_STEP:
            loop.step()
        modes.append(lin.loop_modes(copy.deepcopy(loop)))
    without, with_feedforward = modes
    assert with_feedforward['radius'] < 1.0
    assert with_feedforward['radius'] == pytest.approx(without['radius'], abs=1e-5)
    assert with_feedforward['zeta'] == pytest.approx(without['zeta'], abs=2e-3)


def test_bad_damping_values_are_refused_by_name():
    with pytest.raises(ValueError, match='mode'):
        DampingParams(mode='observer').validate()
    with pytest.raises(ValueError, match='link_damping_nms_per_rad'):
        DampingParams(link_damping_nms_per_rad=(-1.0, 0.0)).validate()
    with pytest.raises(ValueError, match='computation_delay_steps'):
        replace(SCENARIO, computation_delay_steps=2).validate()
    with pytest.raises(ValueError, match='current_loop_bandwidth_rad_s'):
        replace(SCENARIO, current_loop_bandwidth_rad_s=-1.0).validate()
