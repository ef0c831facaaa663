"""
Non-linear high-gain observer of the link state and the process force (eqs. 24-35).

Coordinates (eq. 24, corrected form): z1 = K^-1 J_m N^2 qd_m (known from the
measured motor speed), z2 = q, z3 = qd and, as fourth state, the link
acceleration the process force causes, w = -D(q)^-1 J(q)^T F. Then

    z1' = z2 + K^-1 u - y1 - K^-1 F_m y2            (eq. 25, first line re-derived)
    z2' = z3
    z3' = z4 + psi(z2, z3, y1),  psi = D^-1 [K (y1 - z2) - H(z2, z3) - f_q z3]
    z4' = d/dt w                                     (unknown, the disturbance d)

which is exactly the chain z' = A z + g(z, y, u) + d of eqs. 27-29, so the
observer of eq. 31,

    zhat' = A zhat + g(zbar, y, u) + Gamma_G L (z1_measured - zhat1),

has error poles at -G a (eq. 35) up to the Lipschitz terms of psi. The force is
read back as F = -J^-T D w.

The printed form (``form='literal'``) takes z4 = J^T F and psi of eq. 26. Then
z3' = D^-1 [.. - z4], so the error e4 enters e3' through -D^-1 rather than +I
and the constant term of the error polynomial changes sign: the literal
observer is unstable for every a (docs/observer_derivation.md, test_observer.py).

Sampled data: the estimate stamped t_k is obtained by integrating over
[t_k-1, t_k] with the torque applied during that period and measurements that
follow it (motor position interpolated by a cubic Hermite through the two
samples and their speeds, the speed linearly), never a held measurement.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

from . import validation as check
from .interpolation import hermite_weights, measurement
from .robot import (
    inertia,
    inertia_terms,
    jacobian_terms,
    jacobian_transpose_times,
    RobotModel,
    solve_jacobian_transpose,
)

FORMS = ('corrected', 'literal')
# observer.method: the paper's high-gain observer, or the Kalman filters of core/kalman.py
METHODS = ('hgo', 'kalman', 'ekf')


class NonFiniteEstimateError(ArithmeticError):
    """An estimate that is no longer a finite number: the estimator has diverged."""

    def __init__(self, method: str, step: int, t_s: float, what: str = 'estimate'):
        self.method, self.step, self.t_s, self.what = method, int(step), float(t_s), what
        super().__init__(f'the {method} {what} is not finite at step {int(step)} '
                         f'(t = {float(t_s):.4f} s): the estimator diverged')

    def __reduce__(self):
        # rebuilt from its fields: the default pickle calls __init__ with the message
        # alone, so a worker process that raised it killed its pool (bench/robustness.py)
        return type(self), (self.method, self.step, self.t_s, self.what)


def estimate_is_finite(q_hat: tuple, qd_hat: tuple, force_hat: tuple) -> bool:
    """Whether every component of one estimate (q, qd, F of :meth:`estimate`) is finite."""
    # one test of the sum: any inf or NaN makes it non-finite (inf - inf is NaN), and a
    # step of the loop pays 0.1 us instead of six calls (a sum past 1e308 is diverged too)
    return math.isfinite(q_hat[0] + q_hat[1] + qd_hat[0] + qd_hat[1] + force_hat[0]
                         + force_hat[1])


@dataclass(frozen=True)
class ObserverParams(check.ParameterGroup):
    """
    Observer tuning (paper names) and bounds of eq. 34; each field is a ROS parameter.

    ``method`` picks the estimator (:data:`METHODS`); the ``kalman_*`` fields are read by
    the Kalman filters only (core/kalman.py, docs/estimators.md), the others by ``hgo``
    only, except ``substeps`` (RK4 steps per period of either's prediction).
    """

    method: str = check.param(
        'hgo', "estimator: hgo (the paper's high-gain observer) | kalman (steady-state Kalman "
        'filter) | ekf (extended Kalman filter); read at start only')
    a: float = check.param(2000.0, 'observer pole magnitude: all error poles at -G a (eq. 35)',
                           'rad/s', above=0.0)
    G: float = check.param(1.0, 'high-gain factor (eq. 30)', minimum=1.0)
    form: str = check.param('corrected', 'corrected (w = -D^-1 J^T F as 4th state) | literal '
                            '(eq. 26 as printed)')
    speed_bound_rad_s: float = check.param(5.0, 'M_s: bound on ||qd|| (eq. 34)', 'rad/s',
                                           above=0.0)
    deflection_bound_rad: float = check.param(0.05, 'N_s: bound on ||q - q_m|| (eq. 34)', 'rad',
                                              above=0.0)
    force_bound_n: float = check.param(1000.0, 'F_m: bound on ||F|| (eq. 34; literal form)',
                                       'N', above=0.0)
    jacobian_bound_m: float = check.param(
        1.0, 'bound on ||J^T|| (eq. 34); F_s = bound * F_m (literal form)', 'm', above=0.0)
    substeps: int = check.param(1, 'RK4 steps per control period', minimum=1)
    # Kalman filters (core/kalman.py): force random walk, motor torque noise, quantum
    kalman_force_psd_n2_s: float = check.param(
        1.0, 'kalman/ekf: force random-walk spectral density S_F', 'N^2/s', above=0.0)
    kalman_force_rate_psd_n2_s3: float = check.param(
        1.0e5, 'kalman/ekf: force-rate random-walk density S_R; 0: no force-rate state (set '
        'at start only)', 'N^2/s^3', minimum=0.0)
    kalman_torque_psd_n2m2_s: float = check.param(
        1.0e-4, 'kalman/ekf: motor torque noise density S_m (link side)', 'N^2 m^2 s',
        minimum=0.0)
    kalman_position_noise_counts: float = check.param(
        0.28867513459481287, 'kalman/ekf: position noise, encoder counts RMS (1/sqrt(12): the '
        'quantum)', 'counts', above=0.0)
    kalman_counts_per_rev: int = check.param(
        4096, 'kalman/ekf: encoder counts per rotor revolution', minimum=1)
    kalman_speed_noise_rad_s: float = check.param(
        0.0, 'kalman/ekf: motor speed noise RMS at the gear output; 0: the speed is not used '
        '(encoder only)', 'rad/s', minimum=0.0)
    kalman_min_decay_1_s: float = check.param(
        0.0, 'kalman/ekf: every error mode of the steady-state design decays at least this '
        'fast (prescribed degree of stability); 0: the plain DARE design', '1/s', minimum=0.0)

    def validate(self) -> 'ObserverParams':
        check.choice('method', self.method, METHODS)
        check.scalar('a', self.a, positive=True)
        check.scalar('G', self.G, minimum=1.0)
        check.choice('form', self.form, FORMS)
        check.scalar('speed_bound_rad_s', self.speed_bound_rad_s, positive=True)
        check.scalar('deflection_bound_rad', self.deflection_bound_rad, positive=True)
        check.scalar('force_bound_n', self.force_bound_n, positive=True)
        check.scalar('jacobian_bound_m', self.jacobian_bound_m, positive=True)
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps \
                or self.substeps < 1:
            raise ValueError(f'substeps must be a positive integer, got {self.substeps!r}')
        check.scalar('kalman_force_psd_n2_s', self.kalman_force_psd_n2_s, positive=True)
        check.scalar('kalman_force_rate_psd_n2_s3', self.kalman_force_rate_psd_n2_s3,
                     nonnegative=True)
        check.scalar('kalman_torque_psd_n2m2_s', self.kalman_torque_psd_n2m2_s,
                     nonnegative=True)
        check.scalar('kalman_position_noise_counts', self.kalman_position_noise_counts,
                     positive=True)
        if isinstance(self.kalman_counts_per_rev, bool) \
                or int(self.kalman_counts_per_rev) != self.kalman_counts_per_rev \
                or self.kalman_counts_per_rev < 1:
            raise ValueError('kalman_counts_per_rev must be a positive integer, got '
                             f'{self.kalman_counts_per_rev!r}')
        check.scalar('kalman_speed_noise_rad_s', self.kalman_speed_noise_rad_s,
                     nonnegative=True)
        check.scalar('kalman_min_decay_1_s', self.kalman_min_decay_1_s, nonnegative=True)
        return self

    def gains(self) -> tuple:
        """Gamma_G L of eqs. 30 and 35: (G L1, G^2 L2, G^3 L3, G^4 L4), all poles at -G a."""
        a, g = self.a, self.G
        return (g * 4.0 * a, (g * g) * 6.0 * a * a, (g ** 3) * 4.0 * a ** 3, (g ** 4) * a ** 4)


def saturate(v1: float, v2: float, bound: float) -> tuple:
    """Norm saturation of eqs. 32-33: v if ||v|| <= bound, else v scaled to norm ``bound``."""
    if v1 * v1 + v2 * v2 <= bound * bound:
        return v1, v2
    scale = bound / math.hypot(v1, v2)
    return v1 * scale, v2 * scale


class ObserverConstants(NamedTuple):
    """
    What :meth:`HighGainObserver.derivative` reads, by name (robot model, gains, bounds).

    The hot path unpacks it in one step (4 calls a step: one unpack instead of ~25
    attribute reads), from a plain tuple of these values (exact tuples unpack
    fastest, robot.PlantConstants says why); test_observer.py holds that unpack's
    names equal to these fields.
    """

    c1: float
    c2: float
    deflection_bound: float
    deflection_bound2: float
    speed_bound: float
    speed_bound2: float
    k1: float
    k2: float
    c_a: float
    c_b: float
    c_d: float
    fq1: float
    fq2: float
    fmn2_1: float
    fmn2_2: float
    gain1: float
    gain2: float
    gain3: float
    gain4: float
    literal: bool
    force_saturation: float


class HighGainObserver:
    """
    Eqs. 31-32 for both axes, integrated period by period.

    State ``z`` is the tuple (z1_1, z1_2, z2_1, z2_2, z3_1, z3_2, z4_1, z4_2).
    """

    def __init__(self, params: ObserverParams, model: RobotModel):
        self.params = params.validate()
        if params.method != 'hgo':
            raise ValueError(f"HighGainObserver is method 'hgo', got {params.method!r}: "
                             'use core/kalman.make_observer')
        self.model = model
        self.gain1, self.gain2, self.gain3, self.gain4 = params.gains()
        self.literal = params.form == 'literal'
        self.force_saturation = params.jacobian_bound_m * params.force_bound_n
        self.deflection_bound = params.deflection_bound_rad
        self.speed_bound = params.speed_bound_rad_s
        # z1 = c y2 with c = K^-1 J_m N^2 (eq. 24)
        self.c1 = model.jmn2_1 / model.k1
        self.c2 = model.jmn2_2 / model.k2
        self.z = None
        self._previous = None
        self.constants = ObserverConstants(
            c1=self.c1, c2=self.c2, deflection_bound=self.deflection_bound,
            deflection_bound2=self.deflection_bound ** 2, speed_bound=self.speed_bound,
            speed_bound2=self.speed_bound ** 2, k1=model.k1, k2=model.k2, c_a=model.c_a,
            c_b=model.c_b, c_d=model.c_d, fq1=model.fq1, fq2=model.fq2, fmn2_1=model.fmn2_1,
            fmn2_2=model.fmn2_2, gain1=self.gain1, gain2=self.gain2, gain3=self.gain3,
            gain4=self.gain4, literal=self.literal, force_saturation=self.force_saturation)
        self._constants = tuple(self.constants)
        self._weights = {}

    def reset(self, q_m: tuple, qd_m: tuple, q: tuple = None, qd: tuple = None,
              force: tuple = (0.0, 0.0)) -> None:
        """
        Initialise from the measurement at t_0 (and, if known, the link state and force).

        With only the measurement, the robot is taken at rest with unloaded
        joints (q = q_m, qd = qd_m), which is exact for the scenarios that start
        at rest.
        """
        q = q_m if q is None else q
        qd = qd_m if qd is None else qd
        z4 = self.fourth_state(q, force)
        self.z = (self.c1 * qd_m[0], self.c2 * qd_m[1], float(q[0]), float(q[1]),
                  float(qd[0]), float(qd[1]), z4[0], z4[1])
        self._previous = (tuple(q_m), tuple(qd_m))

    def retuned(self, params: ObserverParams) -> 'HighGainObserver':
        """
        Return an observer with new gains that carries this one's estimate over.

        The next :meth:`step` (the estimate of the next stamp) is the first computed
        with ``params``. The node's runtime retune and replay's recorded changes both
        go through here, so they agree bit for bit.
        """
        if params.method != self.params.method:
            raise ValueError(f'observer.method cannot change at runtime '
                             f'({self.params.method!r} to {params.method!r}): restart')
        fresh = HighGainObserver(params, self.model)
        fresh.z, fresh._previous = self.z, self._previous
        return fresh

    def fourth_state(self, q: tuple, force: tuple) -> tuple:
        """z4 of a known force: w = -D^-1 J^T F (corrected) or J^T F (literal)."""
        t1, t2 = jacobian_transpose_times(self.model, q, force)
        if self.literal:
            return (t1, t2)
        d11, d12, d22 = inertia(self.model, q[1])
        det = d11 * d22 - d12 * d12
        return (-(d22 * t1 - d12 * t2) / det, -(d11 * t2 - d12 * t1) / det)

    def derivative(self, z: tuple, y1: tuple, y2: tuple, u: tuple) -> tuple:
        """
        Right-hand side of eq. 31 with the saturations of eq. 32.

        psi is robot.link_acceleration at (zbar2, zbar3) with the torque K (y1 - zbar2)
        (and, literal form, the external torque zbar4), written out for speed (4 calls
        a step); test_observer.py holds this equal to it bit for bit.
        """
        # the names of ObserverConstants, in its order (test_observer.py checks this unpack)
        (c1, c2, deflection_bound, deflection_bound2, speed_bound, speed_bound2, k1, k2, c_a,
         c_b, c_d, fq1, fq2, fmn2_1, fmn2_2, gain1, gain2, gain3, gain4, literal,
         force_saturation) = self._constants
        z11, z12, z21, z22, z31, z32, z41, z42 = z
        y11, y12 = y1
        y21, y22 = y2
        e1 = c1 * y21 - z11
        e2 = c2 * y22 - z12
        # saturate() of eq. 32, its test inlined: inside the bounds it returns v itself
        dev1, dev2 = y11 - z21, y12 - z22
        if dev1 * dev1 + dev2 * dev2 > deflection_bound2:
            dev1, dev2 = saturate(dev1, dev2, deflection_bound)
        zb22 = y12 - dev2
        zb31, zb32 = z31, z32
        if zb31 * zb31 + zb32 * zb32 > speed_bound2:
            zb31, zb32 = saturate(zb31, zb32, speed_bound)
        bs = c_b * math.sin(zb22)
        bc = c_b * math.cos(zb22)
        r1 = k1 * dev1 + bs * (2.0 * zb31 * zb32 + zb32 * zb32) - fq1 * zb31
        r2 = k2 * dev2 - bs * zb31 * zb31 - fq2 * zb32
        d11 = c_a + 2.0 * bc
        d12 = c_d + bc
        d22 = c_d
        if literal:
            zb41, zb42 = saturate(z41, z42, force_saturation)
            r1 -= zb41
            r2 -= zb42
        det = d11 * d22 - d12 * d12
        psi1 = (d22 * r1 - d12 * r2) / det
        psi2 = (d11 * r2 - d12 * r1) / det
        if literal:
            psi1 -= zb41
            psi2 -= zb42
        return (z21 + (u[0] - fmn2_1 * y21) / k1 - y11 + gain1 * e1,
                z22 + (u[1] - fmn2_2 * y22) / k2 - y12 + gain1 * e2,
                z31 + gain2 * e1,
                z32 + gain2 * e2,
                z41 + psi1 + gain3 * e1,
                z42 + psi2 + gain3 * e2,
                gain4 * e1,
                gain4 * e2)

    def step(self, q_m: tuple, qd_m: tuple, gamma_m_applied: tuple, dt_s: float) -> tuple:
        """
        Advance the estimate from t_k-1 to t_k and return it.

        ``q_m``, ``qd_m``: measurement at t_k; ``gamma_m_applied``: the rotor
        torque held over [t_k-1, t_k). Returns the state tuple ``z`` at t_k.
        """
        if self.z is None:
            raise RuntimeError('observer not initialised: call reset() with the first sample')
        (qa1, qa2), (va1, va2) = self._previous
        qb1, qb2 = q_m
        vb1, vb2 = qd_m
        u = (self.model.n1 * gamma_m_applied[0], self.model.n2 * gamma_m_applied[1])
        n_sub = self.params.substeps
        h = dt_s / n_sub
        z = self.z
        derivative = self.derivative
        points = self._weights.get(dt_s)
        if points is None:
            points = self._weights[dt_s] = stage_points(n_sub, dt_s)
        for i in range(n_sub):
            # the period's ends are the two samples themselves (tau 0 and 1)
            ya = ((qa1, qa2), (va1, va2)) if i == 0 else \
                _measurement_at(points[2 * i], qa1, qa2, va1, va2, qb1, qb2, vb1, vb2)
            ym = _measurement_at(points[2 * i + 1], qa1, qa2, va1, va2, qb1, qb2, vb1, vb2)
            yb = ((qb1, qb2), (vb1, vb2)) if i == n_sub - 1 else \
                _measurement_at(points[2 * i + 2], qa1, qa2, va1, va2, qb1, qb2, vb1, vb2)
            # RK4 written out per component, operation for operation z + (h/2) k etc.
            hh = 0.5 * h
            z1, z2, z3, z4, z5, z6, z7, z8 = z
            a1, a2, a3, a4, a5, a6, a7, a8 = derivative(z, ya[0], ya[1], u)
            b1, b2, b3, b4, b5, b6, b7, b8 = derivative(
                (z1 + hh * a1, z2 + hh * a2, z3 + hh * a3, z4 + hh * a4,
                 z5 + hh * a5, z6 + hh * a6, z7 + hh * a7, z8 + hh * a8), ym[0], ym[1], u)
            c1, c2, c3, c4, c5, c6, c7, c8 = derivative(
                (z1 + hh * b1, z2 + hh * b2, z3 + hh * b3, z4 + hh * b4,
                 z5 + hh * b5, z6 + hh * b6, z7 + hh * b7, z8 + hh * b8), ym[0], ym[1], u)
            d1, d2, d3, d4, d5, d6, d7, d8 = derivative(
                (z1 + h * c1, z2 + h * c2, z3 + h * c3, z4 + h * c4,
                 z5 + h * c5, z6 + h * c6, z7 + h * c7, z8 + h * c8), yb[0], yb[1], u)
            h6 = h / 6.0
            z = (z1 + h6 * (a1 + 2.0 * (b1 + c1) + d1), z2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
                 z3 + h6 * (a3 + 2.0 * (b3 + c3) + d3), z4 + h6 * (a4 + 2.0 * (b4 + c4) + d4),
                 z5 + h6 * (a5 + 2.0 * (b5 + c5) + d5), z6 + h6 * (a6 + 2.0 * (b6 + c6) + d6),
                 z7 + h6 * (a7 + 2.0 * (b7 + c7) + d7), z8 + h6 * (a8 + 2.0 * (b8 + c8) + d8))
        self.z = z
        self._previous = ((qb1, qb2), (vb1, vb2))
        return z

    def estimate(self) -> tuple:
        """Return (q_hat, qd_hat, force_hat) of the current state, force in base_link axes (N)."""
        z = self.z
        q1, q2 = z[2], z[3]
        q12 = q1 + q2
        jac = jacobian_terms(self.model, math.sin(q1), math.cos(q1), math.sin(q12),
                             math.cos(q12))
        d = None if self.literal else inertia_terms(self.model, math.cos(q2))
        force = force_of_fourth_state(jac, d, z[6], z[7])
        return (q1, q2), (z[4], z[5]), force


def force_of_fourth_state(jac: tuple, inertia_terms, w1, w2) -> tuple:
    """
    Force estimate F of the fourth state: J^-T (-D w) (corrected), J^-T z4 (literal: no D).

    ``jac``: row-major J(q); ``inertia_terms``: (d11, d12, d22) of D(q), or None for the
    literal form. Floats or arrays (the batch observer's (m, T) states) alike.
    """
    if inertia_terms is None:
        t1, t2 = w1, w2
    else:
        d11, d12, d22 = inertia_terms
        # J^T F = -D w
        t1 = -(d11 * w1 + d12 * w2)
        t2 = -(d12 * w1 + d22 * w2)
    return solve_jacobian_transpose(jac, t1, t2)


def stage_points(substeps: int, dt_s: float) -> list:
    """
    Return the RK4 stage points of a period: (tau, Hermite weights) at 0, 1/2, 1 of substeps.

    ``2 substeps + 1`` entries; substep i uses entries 2i, 2i + 1, 2i + 2. The
    batch observer takes the same list, so both interpolate at the same points.
    """
    taus = []
    for i in range(substeps):
        taus.append(i / substeps)
        taus.append((i + 0.5) / substeps)
    taus.append(substeps / substeps)
    return [(tau, hermite_weights(tau, dt_s)) for tau in taus]


def _measurement_at(point, qa1, qa2, va1, va2, qb1, qb2, vb1, vb2) -> tuple:
    """Measurement at a stage point of the period: Hermite position, linear speed."""
    tau, weights = point
    if tau == 0.0:
        return (qa1, qa2), (va1, va2)
    if tau == 1.0:
        return (qb1, qb2), (vb1, vb2)
    q1, v1 = measurement(tau, weights, qa1, va1, qb1, vb1)
    q2, v2 = measurement(tau, weights, qa2, va2, qb2, vb2)
    return (q1, q2), (v1, v2)
