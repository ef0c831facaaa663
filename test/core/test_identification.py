"""
Motor-side identification (core/identification.py) against independent references.

- the measured line spectra of a linear two-mass system against its closed-form
  response, eqs. 2-3 linearised and solved in s by hand (matrix two-mass formula);
- noise-free periodic data of the linearised plant: the fit returns the truth from
  a start 20-30 % off;
- the 95 % intervals cover the truth over repeated quantization-like noise;
- a short closed-loop run of the real (non-linear, 12-bit) loop held to loose figures;
- bad inputs refused in one line.
"""

from dataclasses import replace

import numpy as np
import pytest

from flexjoint_ros.core import identification as ident
from flexjoint_ros.core.excitation import Excitation, ExcitationParams
from flexjoint_ros.core.linearization import plant_jacobian, zero_order_hold
from flexjoint_ros.core.plant import rest_state
from flexjoint_ros.core.robot import inertia, RobotModel, RobotParams
from flexjoint_ros.core.scenario import Scenario
from flexjoint_ros.core.simulation import simulate

DT_S = 1e-4
# a short run: 0.2 s periods (odd lines of 5 Hz), two poses; torque excitation, open loop
SHORT = ExcitationParams(enabled=True, pose_q1_rad=(0.0, 0.3), pose_q2_rad=(0.7, 1.9),
                         move_s=0.2, period_s=0.2, periods=3, band_hz=(5.0, 150.0),
                         lines_per_axis=6, amplitude_rad=(1e-4, 1.5e-4), corner_hz=20.0)
TORQUE_NM = (0.3, 0.15)


def closed_form_frf(robot: RobotParams, pose, omega_rad_s) -> np.ndarray:
    """
    q_m / gamma of eqs. 2-3 at rest, linearised by hand: the matrix two-mass formula.

    Link: (D s^2 + f_q s + K) q = K q_m; motor: (J_m N^2 s^2 + F_m s + K) q_m = N gamma + K q,
    so q_m = [M(s) - K L(s)^-1 K]^-1 N gamma, continuous time.
    """
    model = RobotModel(robot)
    d11, d12, d22 = inertia(model, pose[1])
    d = np.array([[d11, d12], [d12, d22]])
    k = np.diag([model.k1, model.k2])
    fq = np.diag([model.fq1, model.fq2])
    jm = np.diag([model.jmn2_1, model.jmn2_2])
    fm = np.diag([model.fmn2_1, model.fmn2_2])
    n = np.diag([model.n1, model.n2])
    out = []
    for w in omega_rad_s:
        s = 1j * w
        link = d * s * s + fq * s + k
        motor = jm * s * s + fm * s + k
        out.append(np.linalg.solve(motor - k @ np.linalg.solve(link, k), n))
    return np.array(out)


def linear_run(robot: RobotParams, params: ExcitationParams, torque_nm=TORQUE_NM) -> tuple:
    """
    (q_m, gamma) of the linearised plant under periodic multisine torques, per pose window.

    Each pose starts in its periodic steady state (solved from one period's response),
    so the windows hold exact periodic data (zero outside them).
    """
    excitation = Excitation(params)
    n_total = int(round(params.duration_s / DT_S)) + 1
    q_m = np.zeros((n_total, 2))
    gamma = np.zeros((n_total, 2))
    n_period = int(round(params.period_s / DT_S))
    tau = np.arange(n_period) * DT_S
    one = np.stack([[excitation.multisine(axis, t)[0] for t in tau] for axis in range(2)],
                   axis=1)
    one = one / np.abs(one).max(axis=0) * np.asarray(torque_nm)
    for pose, start_s, periods in excitation.analysed_windows():
        a, b, _ = plant_jacobian(RobotModel(robot), rest_state(*pose), (0.0, 0.0), (0.0, 0.0))
        phi, gam = zero_order_hold(a, b, DT_S)
        x = np.zeros(8)
        for g in one:
            x = phi @ x + gam @ g
        # periodic: x0 = Phi^N x0 + x_N(0); the rigid mode makes it singular: least squares
        phi_n = np.linalg.matrix_power(phi, n_period)
        x = np.linalg.lstsq(np.eye(8) - phi_n, x, rcond=None)[0]
        first = int(round(start_s / DT_S))
        for p in range(periods):
            for i, g in enumerate(one):
                k = first + p * n_period + i
                q_m[k] = x[4:6]
                gamma[k] = g
                x = phi @ x + gam @ g
        # a common shift of q and q_m is a rest state: the one whose mean is the pose
        window = slice(first, first + periods * n_period)
        q_m[window] += np.asarray(pose) - q_m[window].mean(axis=0)
    return q_m, gamma


def test_measured_lines_equal_the_closed_form_two_mass_response():
    robot = RobotParams()
    q_m, gamma = linear_run(robot, SHORT)
    spectra = ident.pose_spectra(q_m, gamma, DT_S, Excitation(SHORT))
    for s in spectra:
        # both torques excite every line here (two multisines on the two axes' lines):
        # G Gamma = Q needs G; the model's discrete response agrees with the closed form
        g_closed = closed_form_frf(robot, s.pose, s.omega_rad_s)
        g_model = ident.model_frf(robot, s.pose, s.omega_rad_s, DT_S)
        # zero-order hold: half a period of delay, then O((omega dt)^2)
        delay = np.exp(-0.5j * s.omega_rad_s * DT_S)[:, None, None]
        rel = np.abs(g_model - g_closed * delay) / np.abs(g_closed).max(axis=(1, 2))[:, None,
                                                                                    None]
        assert rel.max() < 2e-3 * (s.omega_rad_s.max() * DT_S / 0.1) + 1e-4
        # and the measured lines are the closed form's response to the measured torque
        predicted = np.einsum('lij,lj->li', g_closed * delay, s.gamma)
        assert np.abs(s.q_m - predicted).max() < 2e-3 * np.abs(s.q_m).max()


def test_noise_free_data_give_the_truth_from_a_start_30_percent_off():
    truth = RobotParams()
    q_m, gamma = linear_run(truth, SHORT)
    start = ident.with_parameters(truth, ident.parameter_vector(truth)
                                  * np.array([1.3, 0.75, 0.8, 1.25, 1.3, 0.7, 0.75, 1.3]))
    result = ident.identify(q_m, gamma, DT_S, SHORT, start)
    # the data are the model's own: only rounding and the periodic start limit the fit
    assert np.abs(result.values / ident.parameter_vector(truth) - 1.0).max() < 1e-6


def test_intervals_cover_the_truth_over_repeated_noise():
    truth = RobotParams()
    rng = np.random.default_rng(5)
    clean_q_m, gamma = linear_run(truth, SHORT)
    windows = np.abs(gamma).sum(axis=1) > 0.0
    t = ident.parameter_vector(truth)
    covered = []
    for _ in range(4):
        # white noise of the 12-bit quantum's size (2 pi / 4096 / N1 / sqrt(12) ~ 3e-6 rad)
        q_m = clean_q_m + windows[:, None] * rng.normal(0.0, 3e-6, clean_q_m.shape)
        result = ident.identify(q_m, gamma, DT_S, SHORT, truth)
        covered.extend((result.ci95[:, 0] <= t) & (t <= result.ci95[:, 1]))
    # 32 intervals at 95 %: fewer than 27 covered has a probability below 1 %
    assert np.sum(covered) >= 27


def test_a_short_closed_loop_run_is_identified_to_loose_figures():
    truth = ident.with_parameters(RobotParams(), ident.parameter_vector(RobotParams())
                                  * np.array([1.15, 0.85, 0.9, 1.1, 1.2, 0.8, 1.1, 0.9]))
    # the real loop (non-linear plant, 12-bit encoder, cascade on Table 1) on one pose,
    # 2.45 s: 4 periods of 0.4 s, odd lines of 2.5 Hz from 2.5 to 150 Hz
    excitation = replace(SHORT, pose_q1_rad=(0.2,), pose_q2_rad=(1.2,), periods=4,
                         move_s=0.05, period_s=0.4, band_hz=(2.5, 150.0))
    scenario = Scenario(process_model='none', excitation=excitation, plant_robot=truth)
    history = simulate(scenario)
    result = ident.identify(history.measured_q_m, history.gamma_m, DT_S, scenario.excitation,
                            scenario.robot)
    error = np.abs(result.values / ident.parameter_vector(truth) - 1.0)
    # measured: K 0.5 / 2.7 %, J_m 0.5 / 1.4 %, f_q 8 / 1 % (f_m unseen in 2.45 s); the
    # bench's goals (1, 2, 10, 25 %) are for the 27 s run of three poses
    assert error[0:2].max() < 0.05
    assert error[2:4].max() < 0.03
    assert error[6:8].max() < 0.2


def test_bad_inputs_are_refused_in_one_line():
    truth = RobotParams()
    q_m, gamma = linear_run(truth, SHORT)
    cases = {
        'not an identification run': (q_m, gamma, replace(SHORT, enabled=False)),
        'too short': (q_m[:len(q_m) // 2], gamma[:len(q_m) // 2], SHORT),
        'saturated': (q_m, gamma * 5.0, SHORT),
        'no excitation': (q_m, gamma * 0.0, SHORT),
        'NaN': (np.where(np.arange(len(q_m))[:, None] == 7, np.nan, q_m), gamma, SHORT),
        'no excitation in the band': (q_m, gamma, replace(SHORT, band_hz=(5.0, 40.0),
                                                          lines_per_axis=2)),
    }
    for words, (q, g, params) in cases.items():
        with pytest.raises(ident.IdentificationError) as error:
            ident.identify(q, g, DT_S, params, truth)
        message = str(error.value)
        assert '\n' not in message and words.split()[-1].lower() in message.lower(), message
