"""Cascade axis controllers: printed gains (eqs. 37-38) and measured loop bandwidths."""

import math

import numpy as np
import pytest

from flexjoint_ros.core.controller import (
    CascadeController,
    ControllerParams,
    gains_from_bandwidths,
    position_loop_gains,
    velocity_loop_gains,
)
from flexjoint_ros.core.robot import RobotParams

ROBOT = RobotParams()
DT_S = 1e-4


def test_gains_reproduce_every_printed_value():
    """Eqs. 37-38 with Table 1 (as corrected) give the paper's printed gains to 3 digits."""
    axes = gains_from_bandwidths(ControllerParams(), ROBOT)
    printed = {'k_i': (4.42e3, 3.00e3), 'k_p': (3.93, 2.67), 'k_ip': (6.28e6, 3.2e6),
               'k_pp': (2.67e2, 2.67e2), 'k_dp': (-0.33, -0.33)}
    for name, values in printed.items():
        for axis, value in enumerate(values):
            ours = getattr(axes[axis], name)
            digits = 2 if name == 'k_dp' else 3
            assert float(f'{ours:.{digits - 1}e}') == pytest.approx(value, rel=1e-9), \
                f'{name} axis {axis + 1}: {ours} vs printed {value}'


def test_gain_functions_match_textbook_forms():
    k_i, k_p = velocity_loop_gains(1800.0, 0.8, 1.5e-4, 0.1099, 7.18e-5)
    assert k_i == pytest.approx(1800.0 ** 2 * 1.5e-4 / 0.1099)
    k_ip, k_pp, k_dp = position_loop_gains(600.0, 1800.0, 157.0)
    assert (k_ip, k_pp, k_dp) == pytest.approx((157 * 4e4, 4 * 600 ** 3 / 1800 ** 2, -1 / 3))


def _rigid_motor_step(theta, omega, gamma, axis, dt_s, substeps=20):
    """Exact-enough rigid rotor J_m th'' = gamma - f_m th' (the model eq. 37 tunes for)."""
    jm = ROBOT.motor_inertias_kg_m2[axis]
    fm = ROBOT.motor_friction_nms_per_rad[axis]
    # linear first-order ODE in omega: closed form over the period
    decay = math.exp(-fm / jm * dt_s)
    omega_inf = gamma / fm
    omega_new = omega_inf + (omega - omega_inf) * decay
    theta_new = theta + omega_inf * dt_s + (omega - omega_inf) * (1.0 - decay) * jm / fm
    return theta_new, omega_new


def _arx_poles(u, y, order, dt_s=DT_S):
    """Continuous-time poles of an ARX(order, order) model fitted to (u, y) sampled at dt_s."""
    n = order
    rows = [np.concatenate([-y[k - n:k][::-1], u[k - n:k][::-1]]) for k in range(n, len(y))]
    theta, *_ = np.linalg.lstsq(np.array(rows), y[n:], rcond=None)
    z_poles = np.roots(np.concatenate([[1.0], theta[:n]]))
    return np.log(z_poles.astype(complex)) / dt_s


def _excitation(n_samples, seed):
    rng = np.random.default_rng(seed)
    # piecewise-constant random levels, 20 samples each: rich up to ~3 kHz
    return np.repeat(rng.standard_normal(n_samples // 20 + 1), 20)[:n_samples]


def _second_order_bandwidth_ratio(xi):
    """-3 dB frequency of w^2 / (s^2 + 2 xi w s + w^2) divided by w (closed form)."""
    c = 1.0 - 2.0 * xi * xi
    return math.sqrt(c + math.sqrt(c * c + 1.0))


def _sine_gain(loop, w_rad_s, periods=12):
    """Steady-state gain of a discrete loop at ``w_rad_s``, fitted over the last half."""
    n = int(periods * 2.0 * math.pi / w_rad_s / DT_S)
    t = np.arange(n) * DT_S
    y = np.array(loop(np.sin(w_rad_s * t)))
    half = slice(n // 2, n)
    basis = np.stack([np.sin(w_rad_s * t[half]), np.cos(w_rad_s * t[half])], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y[half], rcond=None)
    return math.hypot(*coef)


@pytest.mark.parametrize('axis', [0, 1])
def test_velocity_loop_bandwidth_measured_from_frequency_response(axis):
    """
    The simulated discrete velocity loop has the bandwidth of omega_01 = 1800 rad/s.

    The -3 dB frequency is found by bisection on simulated sine responses, then
    expressed as the natural frequency of the continuous second-order design
    (xi = 0.8) that has the same -3 dB frequency.
    """
    def loop(ref):
        ctrl = CascadeController(gains_from_bandwidths(ControllerParams(), ROBOT),
                                 ROBOT.gear_ratios, ROBOT.torque_constants_nm_per_v)
        theta = omega = 0.0
        out = []
        for r in ref:
            out.append(omega)
            gamma = ctrl.velocity_loop(axis, r, omega, DT_S)
            theta, omega = _rigid_motor_step(theta, omega, gamma, axis, DT_S)
        return out

    lo, hi = 500.0, 4000.0
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _sine_gain(loop, mid) > 1.0 / math.sqrt(2.0) else (lo, mid)
    omega_01 = 0.5 * (lo + hi) / _second_order_bandwidth_ratio(0.8)
    assert omega_01 == pytest.approx(1800.0, rel=0.03)


def _position_loop_poles(axis, dt_s):
    ctrl = CascadeController(gains_from_bandwidths(ControllerParams(), ROBOT),
                             ROBOT.gear_ratios, ROBOT.torque_constants_nm_per_v)
    n = ROBOT.gear_ratios[axis]
    ref = _excitation(int(0.6 / dt_s), seed=10 + axis) * 1e-3
    theta = omega = 0.0
    out = []
    for r in ref:
        q_m, qd_m = theta / n, omega / n
        out.append(q_m)
        omega_ref = ctrl.position_loop(axis, r - q_m, -qd_m, dt_s)
        gamma = ctrl.velocity_loop(axis, omega_ref, omega, dt_s)
        theta, omega = _rigid_motor_step(theta, omega, gamma, axis, dt_s)
    return _arx_poles(ref, np.array(out), order=4, dt_s=dt_s)


@pytest.mark.parametrize('axis', [0, 1])
def test_position_loop_bandwidth_measured_from_response(axis):
    """
    Poles identified from a simulated response: geometric mean omega_1 = 600 rad/s.

    Eq. 38 fixes the constant term of the loop polynomial to omega_1^4, so the
    product of the four poles measures omega_1. Sampling at 10 kHz moves it by
    about 4 %; halving the period halves that, as a discretisation effect must.
    """
    poles = _position_loop_poles(axis, DT_S)
    assert np.all(poles.real < 0.0)
    geometric_mean = abs(np.prod(poles)) ** 0.25
    assert geometric_mean == pytest.approx(600.0, rel=0.05)
    design = np.roots([1.0, 2 * 0.8 * 1800.0, 6 * 600.0 ** 2, 4 * 600.0 ** 3, 600.0 ** 4])
    # the three position-loop modes follow the design; the fourth is the velocity
    # loop's own fast pole (2000 rad/s in the design), which sampling moves most
    assert sorted(abs(poles))[:3] == pytest.approx(sorted(abs(design))[:3], rel=0.05)
    assert min(abs(poles)) > 250.0 and max(abs(poles)) > 1800.0
    finer = abs(np.prod(_position_loop_poles(axis, DT_S / 2))) ** 0.25
    assert abs(finer - 600.0) == pytest.approx(abs(geometric_mean - 600.0) / 2, rel=0.2)


def test_integrators_remove_static_error_under_a_load():
    """Type-2 loop: the motor position settles on a constant reference despite a load torque."""
    ctrl = CascadeController(gains_from_bandwidths(ControllerParams(), ROBOT),
                             ROBOT.gear_ratios, ROBOT.torque_constants_nm_per_v)
    n = ROBOT.gear_ratios[0]
    theta = omega = 0.0
    for _ in range(3000):
        q_m, qd_m = theta / n, omega / n
        gamma = ctrl.step((1e-3, 0.0), (0.0, 0.0), (q_m, 0.0), (qd_m, 0.0), DT_S)[0]
        theta, omega = _rigid_motor_step(theta, omega, gamma - 0.05, 0, DT_S)
    assert theta / n == pytest.approx(1e-3, abs=1e-8)


@pytest.mark.parametrize('field, value', [
    ('velocity_bandwidth_rad_s', (-1.0, 1800.0)),
    ('position_bandwidth_rad_s', (600.0,)),
    ('position_bandwidth_rad_s', (2000.0, 600.0)),
    ('velocity_damping_ratio', (0.0, 0.8)),
])
def test_bad_controller_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerParams(**{field: value}).validate()


def _tracking_error_at_constant_acceleration(axis, speed_feedforward, accel_rad_s2=1.1,
                                             duration_s=0.6):
    """Motor position error q_ref - q_m at the end of a ramp q_ref = a t^2 / 2 (rigid rotor)."""
    ctrl = CascadeController(gains_from_bandwidths(ControllerParams(), ROBOT),
                             ROBOT.gear_ratios, ROBOT.torque_constants_nm_per_v,
                             speed_feedforward=speed_feedforward)
    n = ROBOT.gear_ratios[axis]
    theta = omega = error = 0.0
    for k in range(int(round(duration_s / DT_S))):
        t_s = k * DT_S
        q_ref, qd_ref = 0.5 * accel_rad_s2 * t_s ** 2, accel_rad_s2 * t_s
        q_ref_pair, qd_ref_pair = [0.0, 0.0], [0.0, 0.0]
        q_ref_pair[axis], qd_ref_pair[axis] = q_ref, qd_ref
        q_m = [0.0, 0.0]
        qd_m = [0.0, 0.0]
        q_m[axis], qd_m[axis] = theta / n, omega / n
        error = q_ref - q_m[axis]
        gamma = ctrl.step(q_ref_pair, qd_ref_pair, q_m, qd_m, DT_S)[axis]
        theta, omega = _rigid_motor_step(theta, omega, gamma, axis, DT_S)
    return error


@pytest.mark.parametrize('axis', [0, 1])
def test_an_accelerating_reference_costs_n_qdd_over_k_ip_without_the_speed_feedforward(axis):
    """
    The paper's cascade lags a constant acceleration a by e = N a / K_ip; the feedforward not.

    Type 2 through the position integrator, which must wind at N a; the speed feedforward
    N qd_ref leaves the integrator only a constant to hold: no steady error.
    """
    gains = gains_from_bandwidths(ControllerParams(), ROBOT)[axis]
    analytic = ROBOT.gear_ratios[axis] * 1.1 / gains.k_ip          # 2.75e-5 rad
    assert _tracking_error_at_constant_acceleration(axis, False) == pytest.approx(
        analytic, rel=0.01)
    assert abs(_tracking_error_at_constant_acceleration(axis, True)) < 0.01 * analytic


def test_the_speed_feedforward_is_a_boolean():
    with pytest.raises(ValueError, match='speed_feedforward'):
        ControllerParams(speed_feedforward=1).validate()
