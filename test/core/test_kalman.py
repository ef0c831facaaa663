"""
Kalman filters of core/kalman.py against things computed without them.

- the discrete transition the filter designs with (central differences of its RK4
  prediction) equals the zero-order-hold discretisation of the plant's analytic
  Jacobian (core/linearization.py, derived by hand), and the a-posteriori error map
  (I - L C) A built from that analytic A has every eigenvalue inside the unit circle;
- the DARE solution satisfies the Riccati equation, and the time-varying filter (ekf)
  on a noise-free, linear case (the robot at rest, exact measurement) converges to
  the steady-state gain;
- a constant tool force held against the motors is estimated;
- the encoder-only goal on the paper's path shortened to entry and 0.1 s of steady cut,
  with the thresholds of docs/results.md (issue 10's goals, met there).
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from flexjoint_ros.core import metrics
from flexjoint_ros.core.encoder import EncoderQuantizer
from flexjoint_ros.core.kalman import KalmanObserver, make_observer
from flexjoint_ros.core.linearization import plant_jacobian
from flexjoint_ros.core.observer import HighGainObserver, ObserverParams
from flexjoint_ros.core.plant import step as plant_step
from flexjoint_ros.core.robot import (
    inverse_kinematics,
    jacobian,
    jacobian_transpose_times,
    RobotModel,
)
from flexjoint_ros.core.simulation import measure, observe_measurements, simulate
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

SCENARIO = load_scenario()
MODEL = RobotModel(SCENARIO.robot)
DT_S = SCENARIO.control_period_s
Q0 = inverse_kinematics(MODEL, 0.45, -0.26, 1)         # start of the paper path
Q_MID = inverse_kinematics(MODEL, 0.45, 0.0, 1)        # its middle


def _designed(method='kalman', q=Q0, **changes):
    observer = KalmanObserver(ObserverParams(method=method, **changes), MODEL)
    observer.reset(q, (0.0, 0.0))
    observer.design(DT_S)
    return observer


def _analytic_transition(q, n):
    """ZOH of the plant's analytic Jacobian at rest, tau (and its rate) appended."""
    x = (q[0], q[1], 0.0, 0.0, q[0], q[1], 0.0, 0.0)
    a8, _, b_force = plant_jacobian(MODEL, x, (0.0, 0.0), (0.0, 0.0))
    j11, j12, j21, j22 = jacobian(MODEL, *q)
    # tau = J^T F: dx'/dtau = B_F J^-T
    b_tau = b_force @ np.linalg.inv(np.array([[j11, j12], [j21, j22]]).T)
    ac = np.zeros((n, n))
    ac[:8, :8] = a8
    ac[:8, 8:10] = b_tau
    if n == 12:
        ac[8:10, 10:12] = np.eye(2)
    phi = expm(ac * DT_S)
    if n == 12:
        # the filter holds tau over the period and steps it by dt s (the plant holds F):
        # the same map to first order in dt; the plant rows see tau_k only
        phi[8:10, 10:12] = DT_S * np.eye(2)
        phi[:8, 10:12] = 0.0
    return phi


@pytest.mark.parametrize('rate_psd', [0.0, 1e5])
def test_the_designed_transition_is_the_analytic_plant_discretised(rate_psd):
    observer = _designed(kalman_force_rate_psd_n2_s3=rate_psd)
    phi = _analytic_transition(Q0, observer.n)
    # RK4 against expm: |lambda dt| < 0.05, so the two differ by about (lambda dt)^5 / 120;
    # the central differences' rounding is eps / 1e-6 = 2e-10 (entries are up to 8)
    assert np.abs(observer._a0[:, :8] - phi[:, :8]).max() < 1e-7
    tau_columns = phi[:8, 8:]
    assert np.abs(observer._a0[:8, 8:] - tau_columns).max() < 1e-6 * np.abs(tau_columns).max()
    assert np.array_equal(observer._a0[8:], phi[8:])


@pytest.mark.parametrize('changes', [
    {}, {'kalman_force_rate_psd_n2_s3': 0.0, 'kalman_force_psd_n2_s': 30.0},
    {'kalman_force_rate_psd_n2_s3': 1e7, 'kalman_speed_noise_rad_s': 1e-4},
])
@pytest.mark.parametrize('q', [Q0, Q_MID])
def test_linearised_error_dynamics_are_stable_with_the_computed_gain(changes, q):
    observer = _designed(q=q, **changes)
    phi = _analytic_transition(q, observer.n)
    error_map = (np.eye(observer.n) - observer.gain @ observer.c) @ phi
    radius = np.abs(np.linalg.eigvals(error_map)).max()
    assert radius < 1.0
    # ... and the gain designed at the path's start holds at its middle too
    at_mid = (np.eye(observer.n) - _designed(q=Q0, **changes).gain @ observer.c) \
        @ _analytic_transition(Q_MID, observer.n)
    assert np.abs(np.linalg.eigvals(at_mid)).max() < 1.0


def test_the_steady_state_prior_solves_the_riccati_equation():
    observer = _designed()
    a, c, q, r, p = observer._a0, observer.c, observer._q0, observer.r, observer._prior
    s = c @ p @ c.T + r
    residual = a @ p @ a.T - a @ p @ c.T @ np.linalg.solve(s, c @ p @ a.T) + q - p
    assert np.abs(residual).max() <= 1e-9 * np.abs(p).max()
    assert np.all(np.linalg.eigvalsh(p) > -1e-12 * np.abs(p).max())


def test_the_time_varying_filter_converges_to_the_steady_state_gain():
    """At rest with an exact, constant measurement the model stays linear: ekf -> DARE."""
    steady = _designed()
    ekf = KalmanObserver(ObserverParams(method='ekf'), MODEL)
    ekf.reset(Q0, (0.0, 0.0))
    ekf.step(Q0, (0.0, 0.0), (0.0, 0.0), DT_S)
    # start the Riccati recursion far from its fixed point
    ekf.p = 50.0 * ekf.p + np.diag(np.r_[[1e-8] * 8, [1.0] * 4])
    for _ in range(2500):       # measured: 1e-1 after 500 steps, 1e-6 at 1500, 1e-8 at 2500
        ekf.step(Q0, (0.0, 0.0), (0.0, 0.0), DT_S)
    prior = ekf._a0 @ ekf.p @ ekf._a0.T + ekf._q0
    gain = prior @ ekf.c.T @ np.linalg.inv(ekf.c @ prior @ ekf.c.T + ekf.r)
    assert np.abs(gain - steady.gain).max() <= 1e-6 * np.abs(steady.gain).max()
    assert ekf.x == pytest.approx(steady.linearized_at, abs=1e-12)


@pytest.mark.parametrize('method', ['kalman', 'ekf'])
def test_a_constant_force_is_estimated(method):
    """The tool pushed by F and held by the motors' torques: F_hat -> F from F_hat = 0."""
    force = (-25.0, 55.0)
    tau = jacobian_transpose_times(MODEL, Q0, force)
    # static equilibrium: K (q_m - q) = J^T F = N gamma
    q_m = (Q0[0] + tau[0] / MODEL.k1, Q0[1] + tau[1] / MODEL.k2)
    gamma = (tau[0] / MODEL.n1, tau[1] / MODEL.n2)
    x = (Q0[0], Q0[1], 0.0, 0.0, q_m[0], q_m[1], 0.0, 0.0)
    encoder = EncoderQuantizer(SCENARIO.robot.gear_ratios)
    observer = make_observer(ObserverParams(method=method), MODEL)
    y, _ = encoder.step(x[4:6], x[6:8], DT_S)
    observer.reset(y, (0.0, 0.0), q=Q0)
    steps = 3000        # 0.3 s: 12 of the slowest error time constants (24 ms)
    for _ in range(steps):
        x = plant_step(MODEL, x, gamma, force, DT_S)
        y, _ = encoder.step(x[4:6], x[6:8], DT_S)
        observer.step(y, (0.0, 0.0), gamma, DT_S)
    assert x[0:2] == pytest.approx(Q0, abs=1e-12), 'the plant must stay in equilibrium'
    _, _, f_hat = observer.estimate()
    # at rest the force is set by the motor equation, N gamma = K (q_m - q) = J^T F: the
    # quantum moves q (by up to h / 2N) but not F (measured: 7e-5 N after 0.3 s)
    assert np.hypot(f_hat[0] - force[0], f_hat[1] - force[1]) < 1e-3, (method, f_hat)
    assert abs(observer.estimate()[0][1] - Q0[1]) <= 0.5 * encoder.link_quantum_rad(1)


def test_retune_carries_the_state_and_a_method_change_is_refused():
    observer = _designed()
    observer.step(Q0, (0.0, 0.0), (0.0, 0.0), DT_S)
    fresh = observer.retuned(replace(observer.params, kalman_force_psd_n2_s=10.0))
    assert fresh.x == observer.x and fresh.gain is None     # designed again at its next step
    with pytest.raises(ValueError, match='observer.method cannot change at runtime'):
        observer.retuned(replace(observer.params, method='ekf'))
    with pytest.raises(ValueError, match='kalman_force_rate_psd_n2_s3 cannot change'):
        observer.retuned(replace(observer.params, kalman_force_rate_psd_n2_s3=0.0))
    hgo = HighGainObserver(ObserverParams(), MODEL)
    with pytest.raises(ValueError, match='observer.method cannot change at runtime'):
        hgo.retuned(ObserverParams(method='kalman'))


@pytest.mark.parametrize('name, value', [
    ('method', 'kalmann'), ('kalman_force_psd_n2_s', 0.0),
    ('kalman_force_rate_psd_n2_s3', -1.0), ('kalman_position_noise_counts', 0.0),
    ('kalman_counts_per_rev', 0), ('kalman_speed_noise_rad_s', float('nan')),
])
def test_bad_parameters_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        ObserverParams(**{name: value}).validate()


@pytest.fixture(scope='module')
def short_run():
    """Run the paper loop to 0.8 s: ramp, first contact at 0.53 s, entry, 0.1 s of cut."""
    scenario = load_scenario(overrides={'duration_s': 0.8})
    return scenario, simulate(scenario)


def test_encoder_only_goal_on_the_shortened_paper_scenario(short_run):
    """Quantized position, speed by differences: issue 10's goals, measured in results.md."""
    scenario, history = short_run
    q_meas, qd_meas = measure(history, scenario, 'quantized_fd_speed')
    params = ObserverParams(method='kalman')
    q_hat, qd_hat, f_hat = observe_measurements(q_meas, qd_meas, history.gamma_m, params,
                                                scenario.observer_robot, DT_S)
    t_s, x = history.t_s, history.state
    windows = windows_of(scenario, t_s)
    rows = {name: metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat,
                                         qd_hat, f_hat, window)
            for name, window in windows.items()}
    # measured on this run: 8.4 N whole cut, 1.1 N steady max, 1.6 / 0.30 N before contact
    assert rows['whole_cut']['force_err_max_n'] <= 10.0
    assert rows['steady_cut']['force_err_max_n'] <= 5.0
    assert rows['steady_cut']['force_err_rms_n'] <= 1.0
    assert rows['before_contact']['force_err_max_n'] <= 5.0
    assert rows['before_contact']['force_err_rms_n'] <= 1.0
    # the paper's observer on the same measurements is useless (about 1e4 N)
    hgo = observe_measurements(q_meas, qd_meas, history.gamma_m, ObserverParams(),
                               scenario.observer_robot, DT_S)[2]
    assert np.abs(hgo - history.force).max() > 1e3
