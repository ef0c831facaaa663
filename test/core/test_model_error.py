"""
Model error: the scaled robot model, and what each error does to the estimates.

The physics checks derive the steady-cut bias of the corrected observer by hand
(observer.py, eqs. 24-25, 31) and compare it with an observer pass over a short
run of the paper's scenario with exact measurements:

- the observer keeps its z1 on the measured z1 = K^-1 J_m N^2 qd_m. The motor
  equation then fixes the joint torque it infers, tau = u - F_m qd_m - J_m N^2
  qdd_m, without K, and z1' = z2 + K^-1 (u - F_m y2) - y1 gives
  q_hat = q_m - tau / K_assumed. With K_assumed = (1 + e) K the position is
  off by the deflection times e / (1 + e), and the force, read from tau, is
  not biased (to first order): not e |F|, the naive guess;
- with f_q assumed (1 + e) f_q, psi (eq. 25) removes e f_q qd too much from
  the link acceleration, so w_hat = w + D^-1 e f_q qd and the force estimate
  F = -J^-T D w is biased by -e J^-T f_q qd.
"""

from dataclasses import fields, replace

import numpy as np
import pytest

from flexjoint_ros.core import model_error
from flexjoint_ros.core.kalman import KalmanObserver, make_observer
from flexjoint_ros.core.robot import inertia_array, jacobian_array, RobotModel, RobotParams
from flexjoint_ros.core.simulation import measure, observe_measurements, simulate
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

TRUE = RobotParams()


def _numbers(value):
    return [] if value is None else list(value) if isinstance(value, tuple) else [value]


@pytest.mark.parametrize('group', list(model_error.GROUPS))
@pytest.mark.parametrize('e', [-0.2, 0.05, 0.1])
def test_a_group_scales_exactly_its_fields(group, e):
    given = RobotParams(link_inertia_kg_m2=(0.17, 0.02)) if group == 'link_mass' else TRUE
    assumed = model_error.assumed_robot(given, {group: e})
    for f in fields(RobotParams):
        before, after = _numbers(getattr(given, f.name)), _numbers(getattr(assumed, f.name))
        if f.name in model_error.GROUPS[group]:
            assert after == [v * (1.0 + e) for v in before], f.name
        else:
            assert after == before, f.name


def test_a_link_mass_error_scales_the_inertia_matrix():
    """All masses and (derived) rod inertias by 1 + e: c_a, c_b, c_d of D(q) by 1 + e."""
    nominal = RobotModel(TRUE)
    scaled = RobotModel(model_error.assumed_robot(TRUE, {'link_mass': -0.2}))
    for name in ('c_a', 'c_b', 'c_d'):
        assert getattr(scaled, name) == pytest.approx(0.8 * getattr(nominal, name), rel=1e-14)
    assert (scaled.k1, scaled.jmn2_1, scaled.fq1, scaled.fmn2_1) == \
        (nominal.k1, nominal.jmn2_1, nominal.fq1, nominal.fmn2_1)


def test_zero_error_is_the_nominal_model_bit_for_bit():
    errors = {group: 0.0 for group in model_error.GROUPS}
    assert model_error.assumed_robot(TRUE, errors) is TRUE
    assert model_error.assumed_robot(TRUE, {}) is TRUE
    # an error and its way back by float scaling is not the identity; 0 must not scale at all
    a, b = RobotModel(model_error.assumed_robot(TRUE, errors)), RobotModel(TRUE)
    assert all(getattr(a, s) == getattr(b, s) for s in RobotModel.__slots__ if s != 'params')


@pytest.mark.parametrize('errors, words', [
    ({'stifness': 0.1}, "unknown model error group 'stifness' (known: stiffness,"),
    ({'stiffness': 1.0}, 'model error stiffness must be a relative error in (-1, 1)'),
    ({'rotor_inertia': -1.0}, 'in (-1, 1)'),
    ({'link_mass': float('nan')}, 'in (-1, 1)'),
    ({'joint_friction': '0.1'}, 'model error joint_friction must be a number'),
    ({'motor_friction': True}, 'must be a number'),
])
def test_bad_errors_are_refused_by_name(errors, words):
    with pytest.raises(ValueError) as info:
        model_error.assumed_robot(TRUE, errors)
    assert words in str(info.value) and '\n' not in str(info.value)


def test_label_names_the_nonzero_groups():
    assert model_error.label({}) == 'nominal model'
    assert model_error.label({'stiffness': 0.0}) == 'nominal model'
    assert model_error.label({'stiffness': -0.1, 'link_mass': 0.05, 'joint_friction': 0}) == \
        'model stiffness -10%, link_mass +5%'


@pytest.fixture(scope='module')
def run():
    """1 s of the paper's pass (contact at 0.53 s, steady cut from 0.695 s), exact measurements."""
    scenario = load_scenario(overrides={'duration_s': 1.0})
    history = simulate(scenario)
    q_meas, qd_meas = measure(history, scenario, 'exact')
    window = windows_of(scenario, history.t_s)['steady_cut']
    steady = (history.t_s >= window[0]) & (history.t_s <= window[1])
    assert steady.sum() > 2500

    def observe(group, e):
        robot = model_error.assumed_robot(scenario.observer_robot, {group: e})
        return observe_measurements(q_meas, qd_meas, history.gamma_m, scenario.observer,
                                    robot, ns_to_s(period_ns(scenario.control_period_s)))
    return scenario, history, steady, observe


@pytest.mark.parametrize('e', [-0.1, 0.2])
def test_a_stiffness_error_biases_q_by_the_deflection_not_the_force(run, e):
    scenario, history, steady, observe = run
    q0, _, f0 = observe('stiffness', 0.0)
    q_hat, _, f_hat = observe('stiffness', e)
    x = history.state[steady]
    deflection = x[:, 4:6] - x[:, 0:2]
    predicted = deflection * e / (1.0 + e)
    q_err = q_hat[steady] - x[:, 0:2]
    # about 1e-4 rad against the nominal observer's 3e-9 / 3e-8 rad
    assert np.abs(q0[steady] - x[:, 0:2]).max() < 1e-7
    assert np.abs(q_err - predicted).max(axis=0) == pytest.approx([0, 0], abs=0.01 * np.abs(
        predicted).max())
    # the force: unchanged to first order, far below the naive e |F| (6 N at 10 %)
    naive = abs(e) * np.linalg.norm(history.force[steady], axis=1).mean()
    bias = (f_hat - f0)[steady].mean(axis=0)
    assert naive > 5.0
    assert np.abs(bias).max() < 0.002 * naive


@pytest.mark.parametrize('e', [-0.2, 0.1])
def test_a_joint_friction_error_biases_the_force_by_minus_e_jt_inv_fq_qd(run, e):
    scenario, history, steady, observe = run
    _, _, f0 = observe('joint_friction', 0.0)
    _, _, f_hat = observe('joint_friction', e)
    x = history.state
    jac_t = np.transpose(jacobian_array(RobotModel(scenario.robot), x[:, 0:2]), (0, 2, 1))
    torque = e * np.asarray(scenario.robot.joint_friction_nms_per_rad) * x[:, 2:4]
    predicted = -np.linalg.solve(jac_t, torque[..., None])[..., 0][steady]
    measured = (f_hat - f0)[steady]
    assert np.abs(predicted).max() > 3.0 * abs(e)        # a real bias: 0.49 N at 10 %
    assert np.abs(measured - predicted).max() < 0.01 * np.abs(predicted).max()


def test_a_rotor_inertia_error_is_a_z1_error_the_observer_differentiates(run):
    """
    J_m assumed (1 + e) J_m: the observer's z1 = c y2 (c = J_m N^2 / K) is off by n = e c qd_m.

    Linear in n, with poles at -a (eq. 35): the w estimate takes a^4 s^3 / (s + a)^4 n,
    and psi's K (y1 - z2) adds D^-1 e J_m N^2 qdd_m, low-passed alike: so
    dF = -J^-T [D a^4 s^3 / (s + a)^4 n + a^4 / (s + a)^4 e J_m N^2 qdd_m]. At the motor's
    200-250 Hz vibration through the cut the third derivative dominates: tens of N.
    """
    from scipy import signal
    scenario, history, steady, observe = run
    e, dt_s, a = 0.1, ns_to_s(period_ns(scenario.control_period_s)), scenario.observer.a
    _, _, f0 = observe('rotor_inertia', 0.0)
    _, _, f_hat = observe('rotor_inertia', e)
    model = RobotModel(scenario.robot)
    jmn2 = np.array([model.jmn2_1, model.jmn2_2])
    x = history.state
    n = e * jmn2 / np.array([model.k1, model.k2]) * x[:, 6:8]
    poles = np.poly([-a] * 4)
    third = signal.lfilter(*signal.bilinear([a ** 4, 0, 0, 0], poles, fs=1 / dt_s), n, axis=0)
    direct = signal.lfilter(*signal.bilinear([a ** 4], poles, fs=1 / dt_s),
                            e * jmn2 * np.gradient(x[:, 6:8], dt_s, axis=0), axis=0)
    d = inertia_array(model, x[:, 0:2])
    jac_t = np.transpose(jacobian_array(model, x[:, 0:2]), (0, 2, 1))
    torque = np.einsum('nij,nj->ni', d, third) + direct
    predicted = -np.linalg.solve(jac_t, torque[..., None])[..., 0][steady]
    measured = (f_hat - f0)[steady]
    rms = np.sqrt(np.mean(measured ** 2, axis=0))
    assert rms.min() > 1.0                               # 10 %: several N RMS
    assert np.sqrt(np.mean((measured - predicted) ** 2, axis=0)) == pytest.approx(
        [0, 0], abs=0.05 * rms.min())


@pytest.mark.parametrize('e', [-0.1, 0.2])
def test_the_kalman_filter_under_a_stiffness_error_biases_q_like_the_hgo(run, e):
    """
    The filter (default tuning, position only) with K assumed (1 + e) K: the same bias as hgo.

    The only states that can carry a lasting model mismatch are the link states and
    tau; the motor equation has white torque noise only. With the innovation zero-mean,
    the filter's motor equation must hold: (1 + e) K (q_m - q_hat) = K (q_m - q), so
    q_hat - q = deflection * e / (1 + e); its link equation then gives tau_hat = tau
    (the spring torque is the true one), so the force is not biased. The estimate
    follows a changing deflection through the filter, whose slowest error pole has the
    time constant T = -dt / ln|eig((I - L C) A)|max (24 ms): the quasi-static bias is
    exact to within T max |d(bias)/dt| (a first-order lag on a ramp).
    """
    scenario, history, steady, _ = run
    params = replace(scenario.observer, method='kalman').validate()
    assert params.kalman_speed_noise_rad_s == 0.0          # the encoder-only default
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    q_meas, qd_meas = measure(history, scenario, 'exact')

    def observe(robot):
        return observe_measurements(q_meas, qd_meas, history.gamma_m, params, robot, dt_s)
    q0, _, f0 = observe(scenario.observer_robot)
    q_hat, _, f_hat = observe(model_error.assumed_robot(scenario.observer_robot,
                                                        {'stiffness': e}))
    filt = make_observer(params, RobotModel(scenario.observer_robot))
    assert isinstance(filt, KalmanObserver)                # what observe_measurements runs
    filt.reset(q_meas[0], qd_meas[0])
    filt.design(dt_s)
    lag_s = -dt_s / np.log(np.abs(np.linalg.eigvals(filt.error_matrix())).max())
    assert 0.0 < lag_s < 0.1
    x = history.state
    predicted = (x[:, 4:6] - x[:, 0:2]) * e / (1.0 + e)
    lag_bound = lag_s * np.abs(np.gradient(predicted, dt_s, axis=0)[steady]).max(axis=0)
    shift = (q_hat - q0)[steady]       # the nominal filter's own error taken out
    assert np.abs(predicted[steady]).max() > 5e-5          # a real bias: 6e-5..3e-4 rad
    assert np.all(np.abs(shift - predicted[steady]).max(axis=0) < lag_bound)
    assert np.all(lag_bound < 0.05 * np.abs(predicted[steady]).max(axis=0))   # a few %
    # the force: unbiased to first order, far below the naive e |F|
    naive = abs(e) * np.linalg.norm(history.force[steady], axis=1).mean()
    assert np.abs((f_hat - f0)[steady].mean(axis=0)).max() < 0.002 * naive
