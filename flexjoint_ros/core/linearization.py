"""
The closed loop linearised about a point of its path, in discrete time (docs/observer_control.md).

Two independent ways to the one-step map of small deviations, so each checks the other:

- :func:`analytic_loop_matrix`: the derivation. The plant's Jacobian of eqs. 2-3
  written out by hand (partials of D^-1 [K (q_m - q) - H - f_q qd - J^T F] and of
  the motor line), discretised with the inputs held (zero-order hold, the matrix
  exponential); the cascade of eqs. 37-38 as the controller computes it (backward
  Euler integrators); the correction (C1)-(C2) of core/correction.py, whose force
  is the true one (mode ``truth``) or none; the process force's sensitivity to the
  tool position and speed (the cut deepens as the tool moves into the stock), the
  one part taken from the milling model by central differences. Exact measurements.
- :func:`numerical_loop_matrix`: finite differences of one step of the production
  code itself (the plant's RK4, the controller, the correction filter, the process
  force and, in mode ``estimated``, the observer), state by state.

A deviation state: plant x (8), the controller's integrators (position 2, velocity
2), the correction's filtered force (2), then the observer's z (8), the previous
measurement it interpolates from (4) and the torque of the previous step (2).
"""

import copy

import numpy as np
from scipy.linalg import expm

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


def loop_state(loop: ClosedLoop) -> np.ndarray:
    """Return the state of a closed loop as one vector (the module docstring's order)."""
    obs = loop.observer
    (pq, pv) = obs._previous
    filtered = loop.correction.force_filtered or (0.0, 0.0)
    return np.array(list(loop.x) + loop.controller.position_integral
                    + loop.controller.velocity_integral + list(filtered) + list(obs.z)
                    + list(pq) + list(pv) + list(loop.gamma_prev), dtype=float)


def set_loop_state(loop: ClosedLoop, state) -> None:
    """Put ``state`` (as :func:`loop_state` orders it) into ``loop``."""
    v = [float(x) for x in state]
    loop.x = tuple(v[0:8])
    loop.controller.position_integral = v[8:10]
    loop.controller.velocity_integral = v[10:12]
    loop.correction.force_filtered = (v[12], v[13])
    loop.observer.z = tuple(v[14:22])
    loop.observer._previous = ((v[22], v[23]), (v[24], v[25]))
    loop.gamma_prev = (v[26], v[27])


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
    Finite-difference Jacobian (28x28) of one step of the production loop from ``loop``.

    Each state is moved up and down by ``rel_step`` (relative, at least absolute 1e-7)
    in a copy of the loop, which runs one step; the loop itself is left as it was.
    """
    base = loop_state(loop)
    size = len(base)
    out = np.zeros((size, size))
    for i in range(size):
        h = rel_step * max(1.0, abs(base[i]))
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


def analytic_loop_matrix(loop: ClosedLoop) -> np.ndarray:
    """
    Return the derived one-step map (14x14) of plant, integrator and filter deviations.

    Mode none or truth (no observer in the loop: its deviations do not reach the
    plant), exact measurements; linearised about ``loop``'s state at its step k.
    """
    scenario = loop.scenario
    mode = scenario.correction.mode
    if mode not in ('none', 'truth'):
        raise ValueError(f'the analytic loop has no observer: mode none or truth, got {mode!r}')
    if scenario.encoder_case != 'exact':
        raise ValueError('the analytic loop assumes exact measurements')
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
    # the torque of step k at the point: the plant's Jacobian is taken with it held
    gamma = copy.deepcopy(loop).step()[4]
    a_c, b_gamma, b_force = plant_jacobian(plant_model, x, gamma, force)
    phi, gam_gamma = zero_order_hold(a_c, b_gamma, dt)
    _, gam_force = zero_order_hold(a_c, b_force, dt)
    dfdq, dfdqd = force_sensitivity(loop.process, plant_model, x)

    size = BASE_SIZE
    # the process force of step k, from the plant state of step k
    f_row = np.zeros((2, size))
    f_row[:, 0:2] = dfdq
    f_row[:, 2:4] = dfdqd
    # the correction (C1)-(C2): filtered force, offset and its rate (all zero in mode none)
    filt = np.eye(2, size, 12)
    offset = np.zeros((2, size))
    rate = np.zeros((2, size))
    if mode == 'truth':
        alpha = -np.expm1(-scenario.correction.force_filter_rad_s * dt)
        filt = alpha * f_row + (1 - alpha) * np.eye(2, size, 12)
        k_inv = np.diag([1 / model.k1, 1 / model.k2])

        def jt_at(t):
            return np.array(jacobian(model, *joint_reference(model, scenario.path, t)[0])
                            ).reshape(2, 2).T

        h = 1e-5
        offset = k_inv @ jt_at(t_s) @ filt
        # d/dt of K^-1 J(q_ref)^T F_f: the reference moves, and the filter's increment
        rate = (k_inv @ (jt_at(t_s + h) - jt_at(t_s - h)) / (2 * h) @ filt
                + k_inv @ jt_at(t_s) @ (filt - np.eye(2, size, 12)) / dt)
    # the cascade, as CascadeController.step computes it (eqs. 37-38)
    e = offset - np.eye(2, size, 4)                 # q_m,ref - q_m
    e_rate = rate - np.eye(2, size, 6)              # qd_m,ref - qd_m
    pos_int = np.eye(2, size, 8) + e * dt
    omega_ref = (kpp * n)[:, None] * e + (kdp * n)[:, None] * e_rate + kip[:, None] * pos_int
    speed = np.diag(n) @ np.eye(2, size, 6)         # rotor speed N qd_m
    vel_int = np.eye(2, size, 10) + (omega_ref - speed) * dt
    gamma_row = (ke * ki)[:, None] * vel_int - (ke * kp)[:, None] * speed
    out = np.zeros((size, size))
    out[PLANT, PLANT] = phi
    out[PLANT] += gam_gamma @ gamma_row + gam_force @ f_row
    out[8:10] = pos_int
    out[10:12] = vel_int
    out[FILTER] = filt
    return out


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest |eigenvalue|: below 1, deviations of the frozen-time loop decay."""
    return float(np.abs(np.linalg.eigvals(matrix)).max())
