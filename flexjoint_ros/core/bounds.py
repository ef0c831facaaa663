"""
What a run's figures can be judged against: the integration limit and the derived bounds.

Integration limit. Both estimators integrate a model with RK4 over the control period
(``substeps`` steps of h = dt / substeps). RK4 maps a linear mode lambda to
R(h lambda) per step, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24; a mode is integrated
stably iff |R(h lambda)| <= 1. The high-gain observer's linear part, A - Gamma_G L C of
eqs. 27-35, has every error pole at -G a (four-fold per axis; docs/observer_derivation.md:
the Lipschitz terms of psi, K / D ~ 6e4 s^-2, move them by well under 1 % near the limit):
its estimate is finite only while G a h <= |x_RK4|, x_RK4 = -2.785 the end of RK4's real
stability interval. The Kalman filters predict with the plant model itself (core/kalman.py):
the equivalent check holds the plant's linearised eigenvalues inside the same region.

Derived bounds (docs/observer_derivation.md). Per axis the corrected observer's error
obeys, dropping the psi coupling,

    e' = (A - Gamma_G L C) e + B_d d + B_n n + B_m m,

with d = w' (w = -D^-1 J^T F, the force-caused link acceleration), n the position
measurement's error (the quantum: |n| <= h / 2N), m the error of the measured z1 = c y2
(c = K^-1 J_m N^2; a differenced quantized speed: |m| <= c (h / N / dt + dt sup|qdd_m| / 2)).
Each (input, error) pair's L1 norm of its impulse response bounds the error by the
input's sup: |e| <= ||h||_1 sup|input|. For d these norms are the closed forms 4 / a^3,
6 / a^2, 4 / a of the derivation (G = 1); the others are computed the same way.

Tool error: the cascade servoes the motor side, so the tool lags by the joint deflection
of eq. 2 the loop leaves uncompensated (core/correction.py, eq. C1), mapped through J:
the compliance prediction; the controller then holds the motors to within one count,
which adds the tool quantum J h / N.
"""

import functools
import math

import numpy as np

from .correction import link_deflection, PathCorrection
from .plant import derivative as plant_derivative
from .robot import inertia_array, jacobian_array, RobotModel


def rk4_amplification(z):
    """R(z) of classical RK4: the factor one step multiplies the linear mode z = h lambda by."""
    return 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0


def _rk4_real_limit() -> float:
    """Return the end of RK4's real stability interval: the negative real root of R(x) = 1."""
    # R(x) - 1 = x (1 + x/2 + x^2/6 + x^3/24): its cubic factor has one real root
    roots = np.roots([1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0])
    return float(min(r.real for r in roots if abs(r.imag) < 1e-12))


RK4_REAL_LIMIT = _rk4_real_limit()   # -2.7853
# |h lambda| below which RK4's local error of a mode, |R(z) - e^z| ~ |z|^5 / 120, is under
# double rounding (2^-52): more substeps than that for the fastest mode change the
# estimate by rounding only, and cost their time (each is four model evaluations).
RK4_ROUNDOFF_STEP = (120.0 * 2.0 ** -52) ** 0.2    # 1.93e-3


def hgo_gain_limit(G: float, substeps: int, dt_s: float) -> float:
    """Largest observer.a whose error poles -G a RK4 integrates at ``dt_s`` / ``substeps``."""
    return -RK4_REAL_LIMIT * substeps / (G * dt_s)


# What one observer substep costs (bench/observer_substeps.py, hgo, this machine, quiet):
# the cap's time per control step is about cap x this.
SUBSTEP_COST_US = 40


def substeps_limit(params, model: RobotModel, dt_s: float) -> tuple:
    """
    Return (the most ``substeps`` that can change an estimate, the fastest mode in rad/s).

    The fastest mode the estimator integrates: the hgo's error poles G a and the plant's
    own modes (its linearisation), the Kalman filters' the plant's. Past
    ``|h lambda| = RK4_ROUNDOFF_STEP`` a substep's error is rounding; the cap bounds
    what ``observer.substeps`` may cost (100000 hung the observer).
    """
    fastest = float(np.abs(_plant_eigenvalues(model)).max())
    if params.method == 'hgo':
        fastest = max(fastest, params.G * params.a)
    return max(1, math.ceil(fastest * dt_s / RK4_ROUNDOFF_STEP)), fastest


def _plant_eigenvalues(model: RobotModel) -> np.ndarray:
    """Eigenvalues of the plant's linearisation at rest, unloaded, over the elbow's range."""
    out = []
    for q2 in (0.3, 0.5 * math.pi, 2.8):
        x0 = np.array([0.0, q2, 0.0, 0.0, 0.0, q2, 0.0, 0.0])
        jac = np.empty((8, 8))
        for i in range(8):
            step = 1e-6 * max(1.0, abs(x0[i]))
            up, down = x0.copy(), x0.copy()
            up[i] += step
            down[i] -= step
            jac[:, i] = (np.array(plant_derivative(model, tuple(up), (0.0, 0.0), (0.0, 0.0)))
                         - np.array(plant_derivative(model, tuple(down), (0.0, 0.0),
                                                     (0.0, 0.0)))) / (2.0 * step)
        out.extend(np.linalg.eigvals(jac))
    return np.array(out)


def check_integrable(params, model: RobotModel, dt_s: float) -> None:
    """
    Raise ValueError naming the parameter if ``params`` cannot be integrated at ``dt_s``.

    ``params``: ObserverParams; ``model``: the robot the estimator assumes. hgo: G a h
    within RK4's real interval (module docstring); kalman, ekf: every plant eigenvalue
    lambda with |R(h lambda)| <= 1. One function for the observer node (start and runtime
    retunes) and every command (run, paper-table, replay, sweep).
    """
    n_sub = int(params.substeps)
    h_s = dt_s / n_sub
    cap, fastest = substeps_limit(params, model, dt_s)
    if n_sub > cap:
        raise ValueError(
            f'substeps = {n_sub}: beyond {cap} the RK4 error of the fastest mode '
            f'({fastest:.4g} rad/s at {dt_s * 1e3:g} ms) is below double rounding '
            f'(|h lambda| <= {RK4_ROUNDOFF_STEP:.3g}): more substeps only cost time '
            f'(about {SUBSTEP_COST_US:g} us each, per step); substeps <= {cap}')
    if params.method == 'hgo':
        limit = hgo_gain_limit(params.G, n_sub, dt_s)
        if params.a > limit:
            raise ValueError(
                f'a = {params.a:g} rad/s with G = {params.G:g} puts the error poles at '
                f"-{params.G * params.a:g} rad/s, outside RK4's stability region at "
                f'{dt_s * 1e3:g} ms / {n_sub} substep{"s" if n_sub > 1 else ""} '
                f'(G a dt / substeps <= {-RK4_REAL_LIMIT:.4f}): a <= {limit:.6g}, or raise '
                'substeps')
        return
    lam = _plant_eigenvalues(model)
    # growth beyond the mode's own (the rigid-body modes sit at 0: R = e^0 = 1, exact)
    excess = np.abs(rk4_amplification(h_s * lam)) - np.maximum(1.0, np.abs(np.exp(h_s * lam)))
    worst = float(1.0 + excess.max())
    if excess.max() > 1e-9:
        fastest = float(np.abs(lam).max())
        raise ValueError(
            f'substeps = {n_sub}: the {params.method} prediction integrates the plant '
            f'(fastest mode {fastest:.4g} rad/s) with |R(h lambda)| = {worst:.4g} > 1 at '
            f'{dt_s * 1e3:g} ms; raise substeps to at least '
            f'{math.ceil(n_sub * fastest * h_s / 2.78):d}')


def _l1_norm(closed_loop: np.ndarray, b: np.ndarray, pole_rad_s: float) -> np.ndarray:
    """L1 norms of the impulse responses from input ``b`` to each state of e' = M e + b u."""
    # the responses are cubics times exp(-p t): 40 / p holds all but ~e^-30 of them
    # scipy here, not at the top: every node imports this module (check_integrable) and
    # scipy.linalg was about 0.3 s of a node's 0.6 s import; only the tools reach this
    from scipy.linalg import expm
    n = 2000
    dt = 40.0 / pole_rad_s / n
    step = expm(closed_loop * dt)
    x = b.astype(float).copy()
    total = np.zeros(len(b))
    previous = np.abs(x)
    for _ in range(n):
        x = step @ x
        current = np.abs(x)
        total += 0.5 * (previous + current) * dt
        previous = current
    return total


@functools.lru_cache(maxsize=64)
def error_gains(a: float, G: float) -> dict:
    """
    L1 gains of the high-gain observer's error chain, per axis: {input: (q, qd, w)}.

    Inputs (module docstring): ``d`` = w' (rad/s^3), ``n`` the position measurement's
    error (rad), ``m`` the measured z1's error (rad). Outputs: e_q (rad), e_qd (rad/s),
    e_w (rad/s^2) per unit sup of the input. For d with G = 1: (4 / a^3, 6 / a^2, 4 / a).
    """
    l1, l2, l3, l4 = (G * 4.0 * a, (G * G) * 6.0 * a * a, (G ** 3) * 4.0 * a ** 3,
                      (G ** 4) * a ** 4)
    closed = np.array([[-l1, 1.0, 0.0, 0.0], [-l2, 0.0, 1.0, 0.0], [-l3, 0.0, 0.0, 1.0],
                       [-l4, 0.0, 0.0, 0.0]])
    inputs = {'d': np.array([0.0, 0.0, 0.0, 1.0]), 'n': np.array([1.0, 0.0, 0.0, 0.0]),
              'm': -np.array([l1, l2, l3, l4])}
    return {name: tuple(_l1_norm(closed, b, G * a)[1:]) for name, b in inputs.items()}


def _mask(t_s, window, memory_s: float = 0.0):
    return (t_s >= window[0] - memory_s) & (t_s <= window[1])


def force_caused_acceleration_rate(model: RobotModel, q: np.ndarray, force: np.ndarray,
                                   t_s: np.ndarray) -> np.ndarray:
    """Return w' per axis (n, 2): w = -D^-1 J^T F of the true state and force, differentiated."""
    jtf = np.einsum('nji,nj->ni', jacobian_array(model, q), force)
    w = -np.linalg.solve(inertia_array(model, q), jtf[..., None])[..., 0]
    return np.gradient(w, t_s, axis=0)


def _spectral_norm_2x2(m: np.ndarray) -> np.ndarray:
    """Largest singular value of each (n, 2, 2) matrix, closed form (no n SVDs)."""
    a, b, c, d = m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1]
    s = a * a + b * b + c * c + d * d
    det = a * d - b * c
    return np.sqrt(0.5 * (s + np.sqrt(np.maximum(s * s - 4.0 * det * det, 0.0))))


def observer_bound_inputs(model: RobotModel, history) -> dict:
    """
    Return the per-step sups the observer bounds read, from a run's truth (once a table).

    {"wdot": |w'| (n, 2), "qdd_m": |qdd_m| (n, 2), "w_to_force": ||J^-T D|| (n,)}.
    """
    t_s, q = history.t_s, history.state[:, :2]
    jt = jacobian_array(model, q).transpose(0, 2, 1)
    return {'wdot': np.abs(force_caused_acceleration_rate(model, q, history.force, t_s)),
            'qdd_m': np.abs(np.gradient(history.state[:, 6:8], t_s, axis=0)),
            'w_to_force': _spectral_norm_2x2(np.linalg.solve(jt, inertia_array(model, q)))}


def observer_bounds(model: RobotModel, params, inputs: dict, t_s: np.ndarray, window,
                    link_quantum_rad, speed_differenced: bool, dt_s: float) -> dict:
    """
    Return the derived bounds {q_err_max_rad: [2], qd_err_max_rad_s: [2], force_err_max_n}.

    For the high-gain observer (``params.method`` hgo, corrected form) over ``window``,
    from the run's ``inputs`` (:func:`observer_bound_inputs`), for the measurement case
    given by ``link_quantum_rad`` (h / N per axis; 0: exact positions) and
    ``speed_differenced`` (the speed differenced from the quantized position). None for
    the Kalman filters and the literal form: their error has no such closed bound.
    """
    if params.method != 'hgo' or params.form != 'corrected':
        return None
    gains = error_gains(float(params.a), float(params.G))
    # the error remembers its inputs over ~40 time constants before the window
    m = _mask(t_s, window, 40.0 / (params.G * params.a))
    if not m.any():
        return None
    d = inputs['wdot'][m].max(axis=0)
    quantum = np.asarray(link_quantum_rad, dtype=float)
    n = 0.5 * quantum
    if speed_differenced:
        # a backward difference: two roundings of h / 2N over dt, and its lag dt / 2 qdd_m
        c = np.array([model.jmn2_1 / model.k1, model.jmn2_2 / model.k2])
        mz = c * (quantum / dt_s + 0.5 * dt_s * inputs['qdd_m'][m].max(axis=0))
    else:
        mz = np.zeros(2)
    bound = {out: gains['d'][i] * d + gains['n'][i] * n + gains['m'][i] * mz
             for i, out in enumerate(('q', 'qd', 'w'))}
    return {'q_err_max_rad': bound['q'].tolist(), 'qd_err_max_rad_s': bound['qd'].tolist(),
            'force_err_max_n': float(inputs['w_to_force'][m].max()
                                     * np.linalg.norm(bound['w']))}


def fed_forward_force(correction_params, model: RobotModel, path, source: np.ndarray,
                      dt_s: float) -> np.ndarray:
    """Return the correction's filtered force (eq. C2) of each step, from ``source``."""
    correction = PathCorrection(correction_params, model, path)
    out = np.empty_like(source)
    for k, force in enumerate(source.tolist()):
        correction.filter_force(force, dt_s)
        out[k] = correction.force_filtered
    return out


def tool_error_prediction(model: RobotModel, scenario, history, link_quantum_rad,
                          estimate: np.ndarray = None) -> tuple:
    """
    Return the compliance prediction of |tool error| (along, across), m, per step (n,).

    The joint deflection the loop leaves uncompensated (eq. C1 at the reference): all of
    K^-1 (J^T F + inverse dynamics) without correction; with a correction, the force it
    did not cancel, F - F_f (F_f its filtered force of ``estimate`` or the truth), plus
    the dynamics if it feeds none. Mapped through J onto the path's axes, plus the tool
    quantum ||J diag(h / N)|| the motor servo leaves.
    """
    t_s = history.t_s
    dt_s = float(np.median(np.diff(t_s))) if len(t_s) > 1 else scenario.control_period_s
    params = scenario.correction
    force = history.force
    if params.mode == 'none':
        residual, with_dynamics = force, True
    else:
        source = force if params.mode == 'truth' else estimate
        fed = fed_forward_force(params, model, scenario.path, source, dt_s)
        residual, with_dynamics = force - fed, not params.inverse_dynamics
    q_ref, qd_ref = history.q_ref, history.qd_ref
    qdd_ref = np.gradient(qd_ref, t_s, axis=0) if len(t_s) > 1 else np.zeros_like(qd_ref)
    deflection = np.array([link_deflection(model, q, qd, qdd, f, with_dynamics)
                           for q, qd, qdd, f in zip(q_ref.tolist(), qd_ref.tolist(),
                                                    qdd_ref.tolist(), residual.tolist())])
    jac = jacobian_array(model, history.state[:, :2])
    tool = np.einsum('nij,nj->ni', jac, deflection.reshape(-1, 2))
    ex, ey = scenario.path.line_direction
    quantum = _spectral_norm_2x2(jac * np.asarray(link_quantum_rad)[None, None, :])
    return (np.abs(tool[:, 0] * ex + tool[:, 1] * ey) + quantum,
            np.abs(-tool[:, 0] * ey + tool[:, 1] * ex) + quantum)


def window_max(t_s: np.ndarray, values: np.ndarray, window) -> float:
    """Max of ``values`` over ``window`` (0.0 if it holds no sample)."""
    m = _mask(t_s, window)
    return float(values[m].max()) if m.any() else 0.0


# An eigenvalue of the one-step map above 1 by more than this is growth, not the rounding
# of a mode that holds (integrators, a held filter: z = 1 exactly in exact arithmetic).
LOOP_RADIUS_TOLERANCE = 1e-9


def loop_radius(scenario) -> float:
    """
    Return the spectral radius of the one-step map of ``scenario``'s loop at step 1.

    The frozen-time loop at rest on its path (core/linearization.operating_loop, k = 1):
    the analytic map where it applies (0.1-0.2 s), else finite differences (about 1.5 s).
    """
    from . import linearization as lin  # it imports the simulation, which imports us
    loop = lin.operating_loop(scenario, 1)
    try:
        matrix = lin.analytic_loop_matrix(loop)
    except ValueError:
        matrix = lin.numerical_loop_matrix(loop)
    return lin.spectral_radius(matrix)


def check_loop_stable(scenario) -> None:
    """
    Raise ValueError if ``scenario``'s closed loop is unstable at its first step.

    A tuning (controller damping ratios and bandwidths, correction, damping) whose
    one-step map has an eigenvalue outside the unit circle diverges from any
    disturbance: velocity_damping_ratio 0.05 gives a radius of 1.0111 (the plant went
    to 6.8e22 rad, then NaN). Refused from the linearisation, not from a hand-set
    bound on the ratio. ``scenario``: core.scenario.Scenario.
    """
    radius = loop_radius(scenario)
    if not radius <= 1.0 + LOOP_RADIUS_TOLERANCE:
        raise ValueError(
            f'the closed loop is unstable: its one-step map at rest on the path has a '
            f'spectral radius of {radius:.6g} > 1 (core/linearization), with controller '
            f'velocity_damping_ratio {list(scenario.controller.velocity_damping_ratio)}, '
            f'position_bandwidth_rad_s {list(scenario.controller.position_bandwidth_rad_s)}, '
            f'velocity_bandwidth_rad_s {list(scenario.controller.velocity_bandwidth_rad_s)}'
            f', correction {scenario.correction.mode}: raise the damping ratios')
