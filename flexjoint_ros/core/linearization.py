"""
The closed loop linearised about a point of its path, in discrete time (docs/observer_control.md).

Two independent ways to the one-step map of small deviations, so each checks the other:

- :func:`analytic_loop_matrix`: the derivation. The plant's Jacobian of eqs. 2-3
  written out by hand (partials of D^-1 [K (q_m - q) - H - f_q qd - J^T F] and of
  the motor line), discretised with the inputs held (zero-order hold, the matrix
  exponential); the cascade of eqs. 37-38 as the controller computes it (backward
  Euler integrators); the correction (C1)-(C2) of core/correction.py, whose force
  is the true one (mode ``truth``) or none; the joint-mode damping (D1) of
  core/damping.py with the true link speed (``truth``) or none; the process
  force's sensitivity to the tool position and speed (the cut deepens as the tool
  moves into the stock), the one part taken from the milling model by central
  differences. Exact measurements.
- :func:`numerical_loop_matrix`: finite differences of one step of the production
  code itself (the plant's RK4, the controller, the correction filter, the process
  force and, in mode ``estimated``, the observer), state by state.

A deviation state: plant x (8), the controller's integrators (position 2, velocity
2), the correction's filtered force (2), then the observer's z (8), the previous
measurement it interpolates from (4) and the torque of the previous step (2);
with the real actuator also the torque pending in the computation delay
(2) and the current loop's torque (2).
"""

import copy
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.linalg import expm

from . import model_error
from .encoder import EncoderQuantizer
from .kalman import force_of_joint_torque, KalmanObserver
from .robot import coriolis, inertia, jacobian, RobotModel
from .simulation import ClosedLoop, tool_point
from .trajectory import joint_reference

PLANT, INTEGRATORS, FILTER = slice(0, 8), slice(8, 12), slice(12, 14)
BASE_SIZE = 14     # plant, integrators, filter: what the analytic loop covers


def plant_jacobian(model: RobotModel, x, gamma, force) -> tuple:
    """
    Partial derivatives of eqs. 2-3 at (x, gamma, F): (A 8x8, B_gamma 8x2, B_F 8x2).

    Eq. 2: qdd = D(q2)^-1 r, r = K (q_m - q) - H(q2, qd) - f_q qd - J(q)^T F, with
    D = [[a + 2b c2, d + b c2], [d + b c2, d]] and H = b s2 (-(2 qd1 qd2 + qd2^2), qd1^2).
    dqdd/dz = D^-1 (dr/dz - dD/dz qdd); only q2 moves D (dD/dq2 = -b s2 [[2, 1], [1, 0]]).
    Eq. 3 in link units: qdd_m = (N gamma - K (q_m - q) - F_m qd_m) / (J_m N^2).
    """
    q1, q2, qd1, qd2, qm1, qm2, qdm1, qdm2 = x
    k = np.diag([model.k1, model.k2])
    fq = np.diag([model.fq1, model.fq2])
    s2, c2 = np.sin(q2), np.cos(q2)
    b = model.c_b
    d11, d12, d22 = inertia(model, q2)
    d = np.array([[d11, d12], [d12, d22]])
    d_inv = np.linalg.inv(d)
    j11, j12, j21, j22 = jacobian(model, q1, q2)
    jac = np.array([[j11, j12], [j21, j22]])
    fx, fy = force
    h = np.array(coriolis(model, q2, qd1, qd2))
    r = k @ np.array([qm1 - q1, qm2 - q2]) - h - fq @ np.array([qd1, qd2]) - jac.T @ [fx, fy]
    qdd = d_inv @ r
    # d(J^T F)/dq: J's columns are d(x, y)/dq1 and d(x, y)/dq2 of eq. 1
    l1, l2 = model.l1, model.l2
    c1, s1 = np.cos(q1), np.sin(q1)
    c12, s12 = np.cos(q1 + q2), np.sin(q1 + q2)
    # second derivatives of the tool position: p_ij = d2(x, y)/dq_i dq_j
    p11 = np.array([-l1 * c1 - l2 * c12, -l1 * s1 - l2 * s12])
    p12 = np.array([-l2 * c12, -l2 * s12])
    p22 = p12
    f = np.array([fx, fy])
    djtf_dq = np.array([[p11 @ f, p12 @ f], [p12 @ f, p22 @ f]])
    dh_dq2 = b * c2 * np.array([-(2 * qd1 * qd2 + qd2 * qd2), qd1 * qd1])
    dh_dqd = b * s2 * np.array([[-2 * qd2, -2 * qd1 - 2 * qd2], [2 * qd1, 0.0]])
    dd_dq2 = -b * s2 * np.array([[2.0, 1.0], [1.0, 0.0]])
    dr_dq = -k - djtf_dq
    dr_dq[:, 1] -= dh_dq2
    dqdd_dq = d_inv @ dr_dq
    dqdd_dq[:, 1] -= d_inv @ dd_dq2 @ qdd
    dqdd_dqd = d_inv @ (-dh_dqd - fq)
    dqdd_dqm = d_inv @ k
    a = np.zeros((8, 8))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:2] = dqdd_dq
    a[2:4, 2:4] = dqdd_dqd
    a[2:4, 4:6] = dqdd_dqm
    a[4:6, 6:8] = np.eye(2)
    jmn2 = np.array([model.jmn2_1, model.jmn2_2])
    a[6:8, 0:2] = np.diag([model.k1, model.k2]) / jmn2[:, None]
    a[6:8, 4:6] = -np.diag([model.k1, model.k2]) / jmn2[:, None]
    a[6:8, 6:8] = -np.diag([model.fmn2_1, model.fmn2_2]) / jmn2[:, None]
    b_gamma = np.zeros((8, 2))
    b_gamma[6:8, :] = np.diag([model.n1 / model.jmn2_1, model.n2 / model.jmn2_2])
    b_force = np.zeros((8, 2))
    b_force[2:4, :] = -d_inv @ jac.T
    return a, b_gamma, b_force


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple:
    """
    (Phi, Gamma) of x' = A x + B u with u held over dt_s: one expm of [[A, B], [0, 0]].

    A stack of systems (..., n, n) and (..., n, m) goes through one batched expm
    (core/identification.py: every pose and parameter step of a Jacobian at once).
    """
    n, m = b.shape[-2:]
    block = np.zeros(b.shape[:-2] + (n + m, n + m))
    block[..., :n, :n] = a
    block[..., :n, n:] = b
    e = expm(block * dt_s)
    return e[..., :n, :n], e[..., :n, n:]


def force_sensitivity(process, model: RobotModel, x, step_m: float = 1e-7) -> tuple:
    """dF/dq and dF/dqd (2x2 each) of the process force at the state x (central differences)."""
    def force_of(q, qd):
        return np.array(process(*tool_point(model, q, qd)))

    q, qd = np.array(x[0:2]), np.array(x[2:4])
    dq = np.zeros((2, 2))
    dqd = np.zeros((2, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = step_m
        dq[:, i] = (force_of(q + e, qd) - force_of(q - e, qd)) / (2 * step_m)
        e[i] = step_m * 1e3   # speeds in rad/s: a step of the same relative size
        dqd[:, i] = (force_of(q, qd + e) - force_of(q, qd - e)) / (2 * step_m * 1e3)
    return dq, dqd


@dataclass(frozen=True)
class Part:
    """One named block of the loop's deviation state: its size, how to read and write it."""

    name: str
    size: int
    get: Callable[[ClosedLoop], list]
    put: Callable[[ClosedLoop, list], None]
    # the magnitudes (one per entry) a finite-difference step is relative to (None: 1)
    scale: Callable[[ClosedLoop], np.ndarray] = None


def _put_plant(loop, v):
    loop.x = tuple(v)


def _put_integrators(loop, v):
    loop.controller.position_integral = list(v[0:2])
    loop.controller.velocity_integral = list(v[2:4])


def _put_filter(loop, v):
    loop.correction.force_filtered = (v[0], v[1])


def _put_torque(loop, v):
    loop.gamma_prev = (v[0], v[1])


def _put_hgo_z(loop, v):
    loop.observer.z = tuple(v)


def _put_hgo_previous(loop, v):
    loop.observer._previous = ((v[0], v[1]), (v[2], v[3]))


def _put_kalman_x(loop, v):
    loop.observer.x = tuple(v)


def _upper(n: int) -> tuple:
    return np.triu_indices(n)


def _get_covariance(loop):
    p = loop.observer.p
    return list(p[_upper(len(p))])


def _put_covariance(loop, v):
    n = loop.observer.n
    p = np.zeros((n, n))
    p[_upper(n)] = v
    loop.observer.p = p + np.triu(p, 1).T     # symmetric: each pair moved together


def _covariance_scale(loop) -> np.ndarray:
    """sqrt(P_ii P_jj) of each upper-triangle entry: P's entries span 1e-12 to 1e2."""
    sd = np.sqrt(np.abs(np.diag(loop.observer.p)))
    return np.outer(sd, sd)[_upper(len(sd))]


def _put_encoder(loop, v):
    loop.encoder._previous = (v[0], v[1])


PLANT_PARTS = (
    Part('plant', 8, lambda loop: list(loop.x), _put_plant),
    Part('integrators', 4, lambda loop: list(loop.controller.position_integral)
         + list(loop.controller.velocity_integral), _put_integrators),
    Part('filter', 2, lambda loop: list(loop.correction.force_filtered or (0.0, 0.0)),
         _put_filter),
)
TORQUE_PART = Part('torque', 2, lambda loop: list(loop.gamma_prev), _put_torque)


def observer_parts(observer) -> tuple:
    """
    Return the estimator's deviation parts.

    hgo: z (8) and its previous sample (4); kalman: its
    estimate (10 or 12: prediction and force states; the gain is constant); ekf the
    estimate and its covariance P (the upper triangle: P sets the gain).
    """
    if isinstance(observer, KalmanObserver):
        parts = (Part('estimate', observer.n, lambda loop: list(loop.observer.x),
                      _put_kalman_x),)
        if observer.extended:
            parts += (Part('covariance', observer.n * (observer.n + 1) // 2,
                           _get_covariance, _put_covariance, _covariance_scale),)
        return parts
    return (Part('observer_z', 8, lambda loop: list(loop.observer.z), _put_hgo_z),
            Part('observer_previous', 4,
                 lambda loop: [v for pair in loop.observer._previous for v in pair],
                 _put_hgo_previous))


def _put_delay(loop, v):
    loop.delay.pending = (v[0], v[1])


def _put_current_loop(loop, v):
    loop.torque_state = (v[0], v[1])


ACTUATOR_PARTS = (
    Part('delay', 2, lambda loop: list(loop.delay.pending), _put_delay),
    Part('current_loop', 2, lambda loop: list(loop.torque_state), _put_current_loop),
)


def loop_parts(loop: ClosedLoop) -> tuple:
    """
    Return the parts of ``loop``'s deviation state.

    In order: plant, integrators, correction
    filter, the estimator's (:func:`observer_parts`), the previous torque, and, with a
    speed by differences, the encoder's previous position; with a computation delay
    the torque it holds, with a current loop the amplifier's torque.

    Other modules extend the loop by adding parts here: the matrix and the checks work on
    whatever the list holds.
    """
    parts = PLANT_PARTS + observer_parts(loop.observer) + (TORQUE_PART,)
    if loop.encoder.speed_source == 'finite_difference':
        parts += (Part('encoder', 2, lambda loop: list(loop.encoder._previous),
                       _put_encoder),)
    if loop.delay.steps:
        parts += (ACTUATOR_PARTS[0],)
    if loop.scenario.current_loop_bandwidth_rad_s:
        parts += (ACTUATOR_PARTS[1],)
    return parts


def layout(loop: ClosedLoop) -> dict:
    """Return {part name: slice} of :func:`loop_state`'s vector."""
    out, start = {}, 0
    for part in loop_parts(loop):
        out[part.name] = slice(start, start + part.size)
        start += part.size
    return out


def loop_state(loop: ClosedLoop) -> np.ndarray:
    """Return the state of a closed loop as one vector (:func:`loop_parts`'s order)."""
    return np.array([v for part in loop_parts(loop) for v in part.get(loop)], dtype=float)


def set_loop_state(loop: ClosedLoop, state) -> None:
    """Put ``state`` (as :func:`loop_state` orders it) into ``loop``."""
    v = [float(x) for x in state]
    start = 0
    for part in loop_parts(loop):
        part.put(loop, v[start:start + part.size])
        start += part.size


def loop_at(scenario, k: int) -> ClosedLoop:
    """Run the closed loop of ``scenario`` to the start of step ``k`` (k >= 1)."""
    if k < 1:
        raise ValueError(f'a loop point needs one step of history, got k = {k}')
    loop = ClosedLoop(scenario)
    for _ in range(k):
        loop.step()
    return loop


def numerical_loop_matrix(loop: ClosedLoop, rel_step: float = 1e-7) -> np.ndarray:
    """
    Finite-difference Jacobian (n x n) of one step of the production loop from ``loop``.

    Each state is moved up and down by ``rel_step`` (relative, at least rel_step times
    its part's scale: 1, or sqrt(P_ii P_jj) for the ekf covariance)
    in a copy of the loop, which runs one step; the loop itself is left as it was.
    """
    base = loop_state(loop)
    size = len(base)
    scales = np.concatenate([p.scale(loop) if p.scale else np.ones(p.size)
                             for p in loop_parts(loop)])
    out = np.zeros((size, size))
    for i in range(size):
        # a covariance entry's step is relative to sqrt(P_ii P_jj), not to 1
        h = rel_step * max(scales[i], abs(base[i]))
        ends = []
        for sign in (1.0, -1.0):
            copy_ = copy.deepcopy(loop)
            moved = base.copy()
            moved[i] += sign * h
            set_loop_state(copy_, moved)
            copy_.step()
            ends.append(loop_state(copy_))
        out[:, i] = (ends[0] - ends[1]) / (2 * h)
    return out


def derived_parts(loop: ClosedLoop) -> tuple:
    """
    Return the names of the parts :func:`analytic_loop_matrix` derives, in its order.

    All but the hgo's (its z is taken numerically) and the ekf's covariance (its own
    Riccati map; the estimate's rows use the gain of the current P).
    """
    return tuple(p.name for p in loop_parts(loop)
                 if p.name not in ('observer_z', 'observer_previous', 'covariance'))


def derived_columns(loop: ClosedLoop) -> np.ndarray:
    """Return the indices into :func:`loop_state`'s vector of :func:`derived_parts`, in order."""
    where = layout(loop)
    return np.concatenate([np.arange(where[n].start, where[n].stop)
                           for n in derived_parts(loop)])


def _force_of_estimate(model, x_hat) -> np.ndarray:
    """dF_hat / d(q_hat, tau_hat) (2x4) of F = J(q)^-T tau (central differences)."""
    out = np.zeros((2, 4))
    base = list(x_hat[0:2]) + list(x_hat[8:10])
    for i in range(4):
        h = 1e-7 if i < 2 else 1e-3
        ends = []
        for sign in (1.0, -1.0):
            v = list(base)
            v[i] += sign * h
            ends.append(force_of_joint_torque(model, (v[0], v[1]), (v[2], v[3])))
        out[:, i] = (np.array(ends[0]) - np.array(ends[1])) / (2 * h)
    return out


def analytic_loop_matrix(loop: ClosedLoop) -> np.ndarray:
    """
    Return the derived one-step map of the deviations of :func:`derived_parts`.

    Mode none or truth with any estimator (the hgo's deviations do not reach the plant
    then, and are left out), mode estimated with kalman or ekf (their estimate's map:
    x_hat_k = (I - L C)(A x_hat_k-1 + B_gamma gamma_k-1) + L y_k, with A, B_gamma the
    filter's own Jacobians of its prediction and L its gain; F_hat = J(q_hat)^-T tau_hat).
    Measurements without quantization (its linearisation is the identity: the quantum is
    noise, not dynamics), the speed measured or by backward differences as the encoder
    has it; the damping (D1) none or truth, the ideal actuator (no delay, no current
    loop, no torque limit reached); linearised about ``loop``'s state at its step k.
    """
    scenario = loop.scenario
    mode = loop.correction.params.mode
    observer = loop.observer
    kalman = isinstance(observer, KalmanObserver)
    if mode == 'estimated' and not kalman:
        raise ValueError('the analytic loop derives the Kalman filters only: the hgo in mode '
                         'estimated is taken numerically (numerical_loop_matrix)')
    if loop.encoder.quantize_position:
        raise ValueError('the analytic loop has no quantizer: use linearisable(loop)')
    if scenario.damping.mode == 'estimated':
        raise ValueError('the analytic loop has no hgo: damping none or truth, got '
                         f'{scenario.damping.mode!r}')
    if loop.delay.steps or scenario.current_loop_bandwidth_rad_s:
        raise ValueError('the analytic loop assumes the ideal actuator (no delay, no '
                         'current loop): use numerical_loop_matrix')
    # the plant and the process on the true robot, the cascade and the correction on the model
    model, plant_model = loop.model, loop.plant_model
    dt = loop.dt_s
    gains = loop.controller.gains
    n = np.array(scenario.robot.gear_ratios)
    ke = np.array(scenario.robot.torque_constants_nm_per_v)
    kpp = np.array([g.k_pp for g in gains])
    kdp = np.array([g.k_dp for g in gains])
    kip = np.array([g.k_ip for g in gains])
    ki = np.array([g.k_i for g in gains])
    kp = np.array([g.k_p for g in gains])
    x = loop.x
    t_s = loop.k * dt
    force = loop.process(*tool_point(plant_model, (x[0], x[1]), (x[2], x[3])))
    # the torque (and the estimate) of step k at the point: the Jacobians are taken there
    after = copy.deepcopy(loop)
    gamma = after.step()[4]
    a_c, b_gamma, b_force = plant_jacobian(plant_model, x, gamma, force)
    phi, gam_gamma = zero_order_hold(a_c, b_gamma, dt)
    _, gam_force = zero_order_hold(a_c, b_force, dt)
    dfdq, dfdqd = force_sensitivity(loop.process, plant_model, x)

    where = layout(loop)
    size = sum(p.size for p in loop_parts(loop))

    def unit(name: str, offset: int = 0, rows: int = 2) -> np.ndarray:
        return np.eye(rows, size, where[name].start + offset)

    # the measurement of step k: motor position, and speed measured or by differences
    meas_q = unit('plant', 4)
    if 'encoder' in where:
        meas_qd = (meas_q - unit('encoder')) / dt
    else:
        meas_qd = unit('plant', 6)
    # the process force of step k, from the plant state of step k
    f_row = np.zeros((2, size))
    f_row[:, 0:2] = dfdq
    f_row[:, 2:4] = dfdqd
    rows = {}
    if kalman:
        est = where['estimate']
        a_o, b_o = observer.transition(observer.x, loop.gamma_prev, dt)
        c_o = observer.c
        if observer.extended:
            gain, _ = copy.deepcopy(observer).covariance_update(loop.gamma_prev, dt)
        else:
            gain = observer.gain
        y = np.vstack([meas_q, meas_qd][:len(c_o) // 2])
        pred = a_o @ np.eye(observer.n, size, est.start) + b_o @ unit('torque')
        x_hat = pred - gain @ (c_o @ pred) + gain @ y
        rows['estimate'] = x_hat
        f_hat_row = _force_of_estimate(after.observer.model, after.observer.x) @ np.vstack(
            [x_hat[0:2], x_hat[8:10]])
    # the correction (C1)-(C2): filtered force, offset and its rate (all zero in mode none)
    filt = unit('filter')
    offset = np.zeros((2, size))
    rate = np.zeros((2, size))
    if mode != 'none':
        source = f_row if mode == 'truth' else f_hat_row
        alpha = -np.expm1(-loop.correction.params.filter_rad_s * dt)
        filt = alpha * source + (1 - alpha) * unit('filter')
        k_inv = np.diag([1 / model.k1, 1 / model.k2])

        def jt_at(t):
            return np.array(jacobian(model, *joint_reference(model, scenario.path, t)[0])
                            ).reshape(2, 2).T

        h = 1e-5
        offset = k_inv @ jt_at(t_s) @ filt
        # d/dt of K^-1 J(q_ref)^T F_f: the reference moves, and the filter's increment
        rate = (k_inv @ (jt_at(t_s + h) - jt_at(t_s - h)) / (2 * h) @ filt
                + k_inv @ jt_at(t_s) @ (filt - unit('filter')) / dt)
    # the damping (D1) in mode truth: the motor reference moves by -K^-1 C (qd - qd_ref)
    if scenario.damping.mode == 'truth':
        c = np.array(scenario.damping.link_damping_nms_per_rad) / np.array([model.k1, model.k2])
        offset = offset - c[:, None] * unit('plant', 2)
    # the cascade, as CascadeController.step computes it (eqs. 37-38)
    e = offset - meas_q                             # q_m,ref - q_m
    e_rate = rate - meas_qd                         # qd_m,ref - qd_m
    pos_int = unit('integrators') + e * dt
    omega_ref = (kpp * n)[:, None] * e + (kdp * n)[:, None] * e_rate + kip[:, None] * pos_int
    speed = np.diag(n) @ meas_qd                    # rotor speed N qd_m
    vel_int = unit('integrators', 2) + (omega_ref - speed) * dt
    gamma_row = (ke * ki)[:, None] * vel_int - (ke * kp)[:, None] * speed
    out = np.zeros((size, size))
    out[PLANT, PLANT] = phi
    out[PLANT] += gam_gamma @ gamma_row + gam_force @ f_row
    out[8:10] = pos_int
    out[10:12] = vel_int
    out[FILTER] = filt
    out[where['torque']] = gamma_row
    for name, row in rows.items():
        out[where[name]] = row
    if 'encoder' in where:
        out[where['encoder']] = meas_q
    cols = derived_columns(loop)
    return out[np.ix_(cols, cols)]


def linearisable(scenario, speed_source: str = None) -> ClosedLoop:
    """
    Return a closed loop of ``scenario`` whose encoder does not quantize.

    The quantum is noise, not dynamics: its linearisation is the identity. The speed
    source (measured or by backward differences) is the scenario's case's, or
    ``speed_source``.
    """
    loop = ClosedLoop(scenario)
    source = speed_source or loop.encoder.speed_source
    loop.encoder = EncoderQuantizer(scenario.robot.gear_ratios, scenario.counts_per_rev,
                                    source, quantize_position=False)
    return loop


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest |eigenvalue|: below 1, deviations of the frozen-time loop decay."""
    return float(np.abs(np.linalg.eigvals(matrix)).max())


def _nominal_loop(scenario, speed_source: str = None) -> ClosedLoop:
    """
    Return the unquantized loop of ``scenario``, its correction and damping fed by the truth.

    The damping too: with a model off the plant, the damping from an estimate can run away
    before the point (kalman, rotor inertia -20 %: a non-finite estimate at 0.07 s), and
    the point would never be reached to say why.
    """
    if scenario.correction.mode == 'estimated':
        scenario = replace(scenario, correction=replace(scenario.correction, mode='truth'))
    if scenario.damping.mode == 'estimated':
        scenario = replace(scenario, damping=replace(scenario.damping, mode='truth'))
    return linearisable(scenario, speed_source)


def _as_combination(loop: ClosedLoop, scenario) -> ClosedLoop:
    """Return a copy of the nominal ``loop`` with the correction and damping of ``scenario``."""
    out = copy.deepcopy(loop)
    out.scenario = scenario
    out.correction.set_params(scenario.loop_correction)
    return out


def operating_loop(scenario, k: int, speed_source: str = None) -> ClosedLoop:
    """
    Return the loop of ``scenario`` at the start of step ``k`` on its nominal path.

    Unquantized (:func:`linearisable`). In mode estimated the loop is run to k with the
    correction fed by the true force (and the damping by the true link speed), then
    switched to the estimate (the blend is
    already 1, the filtered forces agree to the estimator's error): a combination that
    is unstable reaches its point on the path instead of running away before it.
    """
    if k < 1:
        raise ValueError(f'a loop point needs one step of history, got k = {k}')
    loop = _nominal_loop(scenario, speed_source)
    for _ in range(k):
        loop.step()
    return _as_combination(loop, scenario)


def least_damped_mode(matrix: np.ndarray, dt_s: float, held: tuple = ()) -> dict:
    """
    Return the frozen-time loop's spectral radius and its least damped mode.

    ``matrix``: a one-step deviation map; ``held``: indices of states that hold by
    construction (eigenvalue 1, e.g. the correction's filter in mode none), left out.
    Each eigenvalue z is the continuous lambda = ln(z) / dt_s; its damping ratio
    zeta = -Re(lambda) / |lambda| (1 for a decaying real mode, below 0 if it grows).
    Returns {'radius': max |z|, 'zeta': the least zeta, 'omega_rad_s': |lambda| of that
    mode, 'slowest_s^-1': the largest Re(lambda)}; zeta >= 0 and radius < 1 alike
    mean stable, and zeta says how much margin the least damped mode has.
    """
    keep = [i for i in range(len(matrix)) if i not in set(held)]
    z = np.linalg.eigvals(matrix[np.ix_(keep, keep)])
    z = z[np.abs(z) > 1e-12]             # a state set each step from others (delay): z = 0
    lam = np.log(z.astype(complex)) / dt_s
    zeta = -lam.real / np.abs(lam)
    worst = int(np.argmin(zeta))
    return {'radius': float(np.abs(z).max()), 'zeta': float(zeta[worst]),
            'omega_rad_s': float(np.abs(lam[worst])), 'slowest_s^-1': float(lam.real.max())}


def loop_modes(loop: ClosedLoop) -> dict:
    """
    :func:`least_damped_mode` of the production loop at ``loop`` (finite differences).

    Any estimator, correction and speed source; the correction's filter is left out in
    mode none (it is not in the paper's loop and holds).
    """
    held = ()
    if loop.correction.params.mode == 'none':
        held = tuple(range(layout(loop)['filter'].start, layout(loop)['filter'].stop))
    return least_damped_mode(numerical_loop_matrix(loop), loop.dt_s, held)


def combination_modes(scenario, points: dict, speed_source: str = None) -> dict:
    """
    Return {point name: :func:`loop_modes`} of ``scenario`` at steps ``points`` {name: k}.

    The combination the scenario holds (observer.method, correction.mode, the speed of
    its encoder case or ``speed_source``) at each point of one run along its nominal
    path (:func:`operating_loop`).
    """
    loop = _nominal_loop(scenario, speed_source)
    out = {}
    for name, k in sorted(points.items(), key=lambda item: item[1]):
        if k < 1:
            raise ValueError(f'a loop point needs one step of history, got {name} = {k}')
        while loop.k < k:
            loop.step()
        out[name] = loop_modes(_as_combination(loop, scenario))
    return out


def model_error_modes(scenario, errors: dict, points: dict, speed_source: str = None) -> dict:
    """
    Return :func:`combination_modes` with the plant true and the model off by ``errors``.

    ``errors``: {group: relative error} of core/model_error.py; the plant and the process
    keep the scenario's true robot, the gains, correction, damping and observer assume the
    model (:func:`model_error.on_assumed_model`). The loop's matrix is the production
    loop's by finite differences, so each part reads its own robot: the plant's Jacobian
    the true one, the observer's and the cascade's the model (docs/observer_control.md,
    the robust design).
    """
    return combination_modes(model_error.on_assumed_model(scenario, errors), points,
                             speed_source)
