"""
High-gain observer (eqs. 24-35): stability of the printed and corrected forms, decay, bounds.

The linearised error dynamics of eq. 36 are the Jacobian of the observer's
right-hand side with respect to its state, at the true state (e = z - zhat, so
de'/de = d f_obs / d zhat). They are computed here by central differences of
``HighGainObserver.derivative`` at configurations along the paper's path.
"""

import ast
import inspect
import math
import textwrap

import numpy as np
import pytest

from flexjoint_ros.core.interpolation import measurement
from flexjoint_ros.core.milling import MillingModel
from flexjoint_ros.core.observer import (
    HighGainObserver,
    ObserverConstants,
    ObserverParams,
    saturate,
    stage_points,
)
from flexjoint_ros.core.robot import (
    inertia_array,
    inverse_kinematics,
    jacobian,
    jacobian_array,
    joint_torque,
    link_acceleration,
    RobotModel,
)
from flexjoint_ros.core.simulation import observe, simulate
from flexjoint_ros.param_files import load_scenario

SCENARIO = load_scenario()
MODEL = RobotModel(SCENARIO.robot)
A = 2000.0


def test_gains_place_all_poles_at_minus_a():
    """Eq. 35: L = (4a, 6a^2, 4a^3, a^4) makes A - LC have a fourfold eigenvalue -a."""
    gains = ObserverParams(a=A, G=1.0).gains()
    companion = np.zeros((4, 4))
    companion[:, 0] = -np.array(gains)
    companion[0, 1] = companion[1, 2] = companion[2, 3] = 1.0
    poly = np.poly(companion)
    assert poly == pytest.approx(np.poly([-A] * 4), rel=1e-12)
    g_gains = ObserverParams(a=A, G=2.0).gains()
    assert g_gains == pytest.approx((8 * A, 24 * A ** 2, 32 * A ** 3, 16 * A ** 4))


def _configurations(count=24):
    """Return the true state and force at ``count`` points of the steady cut, joints deflected."""
    milling = MillingModel(SCENARIO.milling, SCENARIO.workpiece)
    out = []
    for t in np.linspace(0.7, 8.1, count):
        (x, y), (vx, vy) = SCENARIO.path.tool_reference(float(t))
        q = inverse_kinematics(MODEL, x, y, SCENARIO.path.elbow)
        j11, j12, j21, j22 = jacobian(MODEL, *q)
        det = j11 * j22 - j12 * j21
        qd = ((j22 * vx - j12 * vy) / det, (j11 * vy - j21 * vx) / det)
        force = milling.force(x, y, vx, vy)
        jtf = (j11 * force[0] + j21 * force[1], j12 * force[0] + j22 * force[1])
        q_m = (q[0] + jtf[0] / MODEL.k1, q[1] + jtf[1] / MODEL.k2)
        out.append((q, qd, q_m, force))
    return out


def _error_jacobian(form, q, qd, q_m, force):
    observer = HighGainObserver(ObserverParams(a=A, G=1.0, form=form), MODEL)
    observer.reset(q_m, qd, q=q, qd=qd, force=force)
    z0 = np.array(observer.z)
    y1, y2, u = q_m, qd, (0.0, 0.0)
    scale = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-1, 1e-1])
    jac = np.empty((8, 8))
    for i in range(8):
        dz = np.zeros(8)
        dz[i] = 1e-3 * scale[i]
        plus = np.array(observer.derivative(tuple(z0 + dz), y1, y2, u))
        minus = np.array(observer.derivative(tuple(z0 - dz), y1, y2, u))
        jac[:, i] = (plus - minus) / (2.0 * dz[i])
    return jac


def test_literal_form_is_unstable_along_the_path():
    """Eq. 26 as printed: right-half-plane poles at every configuration, a = 2000, G = 1."""
    for q, qd, q_m, force in _configurations():
        eig = np.linalg.eigvals(_error_jacobian('literal', q, qd, q_m, force))
        assert eig.real.max() > 0.05 * A, f'stable at q={q}: {eig}'


def test_corrected_form_is_stable_with_poles_near_minus_a():
    for q, qd, q_m, force in _configurations():
        eig = np.linalg.eigvals(_error_jacobian('corrected', q, qd, q_m, force))
        # psi's Lipschitz terms split the fourfold pole -a: slowest about -0.42 a
        assert eig.real.max() < -0.3 * A, f'slow or unstable at q={q}: {eig}'
        assert np.all(np.abs(eig) < 2.0 * A)


@pytest.fixture(scope='module')
def short_run():
    """Run the closed loop through first contact and 0.4 s of cutting."""
    scenario = load_scenario(overrides={'duration_s': 1.1})
    return scenario, simulate(scenario)


def test_decay_from_a_wrong_initial_state(short_run):
    """Start 1e-3 rad and 10 N off: the corrected observer converges within ~10/a."""
    scenario, history = short_run
    q_hat, qd_hat, f_hat = observe(history, scenario, 'exact',
                                   initial_error=(1e-3, -1e-3, 10.0, 0.0))
    t = history.t_s
    q_err = np.abs(q_hat - history.state[:, :2]).max(axis=1)
    f_err = np.linalg.norm(f_hat - history.force, axis=1)
    assert q_err[0] == pytest.approx(1e-3, rel=1e-6)
    assert f_err[0] == pytest.approx(10.0, rel=1e-6)
    # high-gain peaking first, then exponential decay at rate ~a
    settled = (t > 0.02) & (t < 0.5)       # before first contact
    assert q_err[settled].max() < 1e-8
    assert f_err[settled].max() < 0.05
    # the printed form from the same start: bounded only by its saturations (the
    # force estimate is pinned far off), never converging
    literal = ObserverParams(a=A, G=1.0, form='literal')
    q_lit, _, f_lit = observe(history, scenario, 'exact', observer_params=literal,
                              initial_error=(1e-3, -1e-3, 10.0, 0.0))
    assert np.abs(q_lit - history.state[:, :2])[t < 0.02].max() > 1e-3
    assert np.linalg.norm(f_lit - history.force, axis=1)[settled].min() > 1e3


def _sup_wdot(history, window):
    """Return sup |dw/dt| per axis over ``window``; w = -D^-1 J^T F."""
    q = history.state[:, :2]
    jtf = np.einsum('nji,nj->ni', jacobian_array(MODEL, q), history.force)
    w = -np.linalg.solve(inertia_array(MODEL, q), jtf[..., None])[..., 0]
    wdot = np.gradient(w, history.t_s, axis=0)
    m = (history.t_s >= window[0]) & (history.t_s <= window[1])
    return np.abs(wdot[m]).max(axis=0)


def test_exact_case_errors_within_the_derived_bounds(short_run):
    """
    Exact measurements: errors bounded by the L1 norms of the error impulse responses.

    For error poles all at -a the responses from d = dw/dt to (e_q, e_qd, e_w)
    are (s + 4a), (s^2 + 4as + 6a^2), (s^3 + ... + 4a^3) over (s + a)^4, all with
    non-negative impulse responses, so |e_q| <= 4 sup|d| / a^3, |e_qd| <= 6
    sup|d| / a^2, |e_w| <= 4 sup|d| / a (docs/observer_derivation.md). The
    margin of 25 % covers the Lipschitz coupling through psi.
    """
    scenario, history = short_run
    q_hat, qd_hat, f_hat = observe(history, scenario, 'exact')
    t = history.t_s
    window = (0.53, float(t[-1]))           # first contact onwards
    m = (t >= window[0]) & (t <= window[1])
    d = _sup_wdot(history, window)
    q_err = np.abs(q_hat - history.state[:, :2])[m].max(axis=0)
    qd_err = np.abs(qd_hat - history.state[:, 2:4])[m].max(axis=0)
    assert np.all(q_err <= 1.25 * 4.0 * d / A ** 3)
    assert np.all(qd_err <= 1.25 * 6.0 * d / A ** 2)
    # and the bound is not loose by orders of magnitude
    assert np.all(q_err >= 0.3 * 4.0 * d / A ** 3)
    jt = jacobian_array(MODEL, history.state[m, :2]).transpose(0, 2, 1)
    gain = np.linalg.norm(np.linalg.solve(jt, inertia_array(MODEL, history.state[m, :2])),
                          ord=2, axis=(1, 2)).max()
    f_err = np.linalg.norm(f_hat - history.force, axis=1)[m].max()
    assert f_err <= 1.25 * gain * np.linalg.norm(4.0 * d / A)


def test_saturation_is_a_norm_projection():
    assert saturate(3.0, 4.0, 10.0) == (3.0, 4.0)
    v = saturate(3.0, 4.0, 1.0)
    assert math.hypot(*v) == pytest.approx(1.0)
    assert v[0] / v[1] == pytest.approx(0.75)
    assert saturate(0.0, 0.0, 1.0) == (0.0, 0.0)


def test_estimate_reads_back_a_known_force():
    for form in ('corrected', 'literal'):
        observer = HighGainObserver(ObserverParams(form=form), MODEL)
        q = inverse_kinematics(MODEL, 0.45, 0.0, 1)
        observer.reset(q, (0.0, 0.0), force=(-26.0, 59.0))
        assert observer.estimate()[2] == pytest.approx((-26.0, 59.0), rel=1e-12)


@pytest.mark.parametrize('field, value', [
    ('a', 0.0), ('a', -5.0), ('G', 0.5), ('form', 'printed'), ('substeps', 0),
    ('speed_bound_rad_s', 0.0), ('force_bound_n', -1.0)])
def test_bad_observer_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ObserverParams(**{field: value}).validate()


def test_step_before_reset_is_refused():
    observer = HighGainObserver(ObserverParams(), MODEL)
    with pytest.raises(RuntimeError, match='reset'):
        observer.step((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 1e-4)


def _derivative_of_the_equations(observer, z, y1, y2, u):
    """Eqs. 31-32 composed of saturate() and robot.link_acceleration (the reference)."""
    p, m = observer.params, observer.model
    e1, e2 = observer.c1 * y2[0] - z[0], observer.c2 * y2[1] - z[1]
    dev = saturate(y1[0] - z[2], y1[1] - z[3], p.deflection_bound_rad)
    zbar2 = (y1[0] - dev[0], y1[1] - dev[1])
    zbar3 = saturate(z[4], z[5], p.speed_bound_rad_s)
    external = (0.0, 0.0)
    if observer.literal:
        external = saturate(z[6], z[7], p.jacobian_bound_m * p.force_bound_n)
    # eq. 32 saturates the deflection y1 - z2 itself: the joint torque is K times it
    torque = joint_torque(m, (0.0, 0.0), dev)
    psi = link_acceleration(m, zbar2[1], zbar3, torque, external)
    if observer.literal:
        psi = (psi[0] - external[0], psi[1] - external[1])
    g1, g2, g3, g4 = p.gains()
    return (z[2] + (u[0] - m.fmn2_1 * y2[0]) / m.k1 - y1[0] + g1 * e1,
            z[3] + (u[1] - m.fmn2_2 * y2[1]) / m.k2 - y1[1] + g1 * e2,
            z[4] + g2 * e1, z[5] + g2 * e2,
            z[6] + psi[0] + g3 * e1, z[7] + psi[1] + g3 * e2, g4 * e1, g4 * e2)


@pytest.mark.parametrize('form', ['corrected', 'literal'])
def test_written_out_derivative_is_robots_equations_bit_for_bit(form):
    """derivative() inlines link_acceleration and saturate for speed; in and out of bounds."""
    rng = np.random.default_rng(3)
    params = ObserverParams(form=form, deflection_bound_rad=0.005, speed_bound_rad_s=1.0,
                            force_bound_n=50.0)
    observer = HighGainObserver(params, MODEL)
    for _ in range(300):
        z = tuple(float(v) for v in rng.normal(0.0, [1e-3, 1e-3, 1, 1, 1, 1, 40, 40]))
        # deflections about the bound: K dev of the order of H and f_q qd
        y1 = (z[2] + float(rng.normal(0.0, 0.005)), z[3] + float(rng.normal(0.0, 0.005)))
        y2 = tuple(float(v) for v in rng.normal(0.0, 1.0, 2))
        u = tuple(float(v) for v in rng.normal(0.0, 20.0, 2))
        # z1 next to its measurement c y2: the gain terms do not swamp psi's last bits
        z = (observer.c1 * y2[0] + float(rng.normal(0.0, 1e-13)),
             observer.c2 * y2[1] + float(rng.normal(0.0, 1e-13))) + z[2:]
        assert observer.derivative(z, y1, y2, u) == \
            _derivative_of_the_equations(observer, z, y1, y2, u)


def test_observer_constants_are_unpacked_by_their_names():
    """derivative() unpacks ObserverConstants positionally: each local is the field it names."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(HighGainObserver.derivative)))
    unpacks = [[elt.id for elt in node.targets[0].elts] for node in ast.walk(tree)
               if isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute)
               and node.value.attr == '_constants']
    assert unpacks == [list(ObserverConstants._fields)]


@pytest.mark.parametrize('substeps', [1, 3])
def test_written_out_rk4_is_the_textbook_step_bit_for_bit(substeps):
    """step() writes RK4 out per component; it is the textbook RK4 of derivative()."""
    rng = np.random.default_rng(13)
    observer = HighGainObserver(ObserverParams(substeps=substeps), MODEL)
    dt_s = 1e-4
    for _ in range(20):
        qa, qb = tuple(rng.uniform(-2, 2, 2)), tuple(rng.uniform(-2, 2, 2))
        va, vb = tuple(rng.normal(0, 1, 2)), tuple(rng.normal(0, 1, 2))
        gamma = tuple(rng.normal(0, 0.05, 2))
        observer.reset(qa, va, q=tuple(np.add(qa, 1e-3)), force=(30.0, -20.0))
        z = observer.z
        u = (MODEL.n1 * gamma[0], MODEL.n2 * gamma[1])
        points = stage_points(substeps, dt_s)

        def y_at(point):
            tau, w = point
            if tau in (0.0, 1.0):
                return (qa, va) if tau == 0.0 else (qb, vb)
            (q1, v1), (q2, v2) = (measurement(tau, w, qa[i], va[i], qb[i], vb[i])
                                  for i in range(2))
            return (q1, q2), (v1, v2)

        h = dt_s / substeps
        for i in range(substeps):
            ya, ym, yb = (y_at(points[2 * i + j]) for j in range(3))
            k1 = observer.derivative(z, *ya, u)
            k2 = observer.derivative(tuple(a + 0.5 * h * b for a, b in zip(z, k1)), *ym, u)
            k3 = observer.derivative(tuple(a + 0.5 * h * b for a, b in zip(z, k2)), *ym, u)
            k4 = observer.derivative(tuple(a + h * b for a, b in zip(z, k3)), *yb, u)
            z = tuple(a + h / 6.0 * (b + 2.0 * (c + d) + e)
                      for a, b, c, d, e in zip(z, k1, k2, k3, k4))
        assert observer.step(qb, vb, gamma, dt_s) == z
