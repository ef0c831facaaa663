"""
Kalman filters of the flexible-joint model for encoder measurements (docs/estimators.md).

The high-gain observer differentiates the motor measurement four times (eq. 31),
so a quantized position, or a speed taken from it by differences, drives its
force estimate with h/N-sized steps amplified by (G a)^4. These filters use the
same plant model the other way round: they predict with the applied torque and
correct with the position only, weighting the correction by the noise the
quantum really adds.

State (10): the plant's x = (q1, q2, qd1, qd2, q_m1, q_m2, qd_m1, qd_m2) of
core/plant.py and tau = J(q)^T F, the joint torques of the process force, N m
(torques rather than F: the link dynamics see tau through D^-1 only, so a gain
designed at one configuration holds along the path better than one on F, which
J(q) rotates). Discrete model of one control period dt (the plant holds torque
and force over the period, exactly as the graph does):

    x_k+1   = Phi(x_k, gamma_k, F_k),  F_k = J(q_k)^-T tau_k       plant.step, inputs held
              + Gamma_d v_k            v_k: held motor-side torque noise, var S_m / dt
    tau_k+1 = tau_k + w_k              cov w_k = S_F dt J^T J      force random walk
    y_k     = q_m,k + e_k              var e_k = (n_c 2 pi / (counts N))^2, n_c = 1/sqrt(12)
              [qd_m,k + e'_k           with kalman_speed_noise_rad_s > 0 only]

S_F (``kalman_force_psd_n2_s``, N^2/s) is the spectral density of the force random
walk: over a time T the force is expected to wander by sqrt(S_F T). With
``kalman_force_rate_psd_n2_s3`` S_R > 0 the state gains the force rate s = d tau/dt
(12 states): tau_k+1 = tau_k + dt s_k + w_k, s_k+1 = s_k + w'_k, the integrated
random walk whose rate wanders by sqrt(S_R T) N/s (a ramp, the force's rise at the
tool's entry, is then tracked without a lag; the covariance of (w, w') per force
component is S_F dt [[1, 0], [0, 0]] + S_R [[dt^3/3, dt^2/2], [dt^2/2, dt]]). S_m
(``kalman_torque_psd_n2m2_s``, N^2 m^2 s, link units) is the white torque noise
of the motor equation (friction, cogging, model error). The transition and
input matrices are central differences of this very prediction (plant RK4), so
the gain is designed for the map the filter runs.

Methods:
- ``kalman``: steady-state gain, P from scipy.linalg.solve_discrete_are of the
  model linearised at the configuration of the first measurement (at rest,
  unloaded), non-linear prediction each step;
- ``ekf``: the same prediction with the covariance propagated on the model
  linearised at each step's estimate (Joseph-form update), starting from that
  steady-state P.

"""

import math

import numpy as np

from .observer import HighGainObserver, ObserverParams
from .plant import step as plant_step
from .robot import jacobian, jacobian_transpose_times, RobotModel, solve_jacobian_transpose

STATE_SIZE = 10           # without the force-rate states
KALMAN_METHODS = ('kalman', 'ekf')
# Central-difference steps of the Jacobian of the prediction: angles, speeds, torques.
# The map is linear in tau and gamma and quadratic in the speeds (H), so only the angle
# step carries truncation error (about 1e-12 relative).
_STEPS = (1e-6,) * 2 + (1e-4,) * 2 + (1e-6,) * 2 + (1e-4,) * 2 + (1.0,) * 4


def make_observer(params: ObserverParams, model: RobotModel):
    """Return the estimator of ``params.method``: HighGainObserver or KalmanObserver."""
    params.validate()
    if params.method == 'hgo':
        return HighGainObserver(params, model)
    return KalmanObserver(params, model)


def force_of_joint_torque(model: RobotModel, q: tuple, tau: tuple) -> tuple:
    """Solve J(q)^T F = tau for the tool force F (N, base_link axes)."""
    return solve_jacobian_transpose(jacobian(model, q[0], q[1]), tau[0], tau[1])


def state_size(params: ObserverParams) -> int:
    """10 states, or 12 with the force rate (kalman_force_rate_psd_n2_s3 > 0)."""
    return STATE_SIZE + (2 if params.kalman_force_rate_psd_n2_s3 > 0.0 else 0)


def measurement_matrix(params: ObserverParams) -> np.ndarray:
    """C of y = C x: the motor positions, and the motor speeds if they are measured."""
    rows = [4, 5] + ([6, 7] if params.kalman_speed_noise_rad_s > 0.0 else [])
    c = np.zeros((len(rows), state_size(params)))
    c[range(len(rows)), rows] = 1.0
    return c


def measurement_noise(params: ObserverParams, model: RobotModel) -> np.ndarray:
    """R: position noise kalman_position_noise_counts counts at the gear output, rad^2."""
    count_rad = 2.0 * math.pi / params.kalman_counts_per_rev
    sigma = [params.kalman_position_noise_counts * count_rad / model.n1,
             params.kalman_position_noise_counts * count_rad / model.n2]
    if params.kalman_speed_noise_rad_s > 0.0:
        sigma += [params.kalman_speed_noise_rad_s] * 2
    return np.diag(np.square(sigma))


class KalmanObserver:
    """
    Methods ``kalman`` and ``ekf`` for both axes, period by period.

    The interface is HighGainObserver's (reset, step, estimate, retuned), so the
    node, the core loop and replay drive either the same way. State ``x``: tuple
    of the 10 (12) floats of the module docstring; ``P`` its covariance (ekf).
    """

    def __init__(self, params: ObserverParams, model: RobotModel):
        self.params = params.validate()
        if params.method not in KALMAN_METHODS:
            raise ValueError(f'KalmanObserver is one of {list(KALMAN_METHODS)}, got '
                             f'{params.method!r}')
        self.model = model
        self.extended = params.method == 'ekf'
        self.n = state_size(params)
        self.c = measurement_matrix(params)
        self.r = measurement_noise(params, model)
        self.x = None
        self.p = None              # ekf: covariance after the last update
        self.linearized_at = None  # the state of the first measurement
        self.gain = None           # kalman: steady-state L (n x m)
        self._design_dt_s = None
        self._prior = None         # the DARE solution (a-priori covariance)
        self._a0 = self._q0 = None  # A and Q at the linearisation point (tests, error_matrix)

    # -- start, retune ---------------------------------------------------------------

    def reset(self, q_m: tuple, qd_m: tuple, q: tuple = None, qd: tuple = None,
              force: tuple = (0.0, 0.0)) -> None:
        """
        Initialise from the measurement at t_0, as HighGainObserver.reset.

        The robot is taken at rest with unloaded joints (q = q_m, qd = qd_m) unless
        the link state is given; the gains are designed at this state (first step).
        """
        q = tuple(q_m) if q is None else tuple(q)
        qd = tuple(qd_m) if qd is None else tuple(qd)
        tau = jacobian_transpose_times(self.model, q, force)
        self.x = (float(q[0]), float(q[1]), float(qd[0]), float(qd[1]), float(q_m[0]),
                  float(q_m[1]), float(qd_m[0]), float(qd_m[1]), tau[0], tau[1]) \
            + (0.0,) * (self.n - STATE_SIZE)
        self.linearized_at = self.x
        self.p = None
        self.gain = self._design_dt_s = self._prior = None

    def retuned(self, params: ObserverParams) -> 'KalmanObserver':
        """
        Return a filter with the new noise densities that carries this one's estimate over.

        The state x (and the ekf's covariance P) carry over; the gain of ``kalman`` is
        designed anew from the new densities at the same linearisation point (the first
        measurement's), so a retune never depends on when it happened. The method
        cannot change, nor can the force-rate states come or go (the states differ):
        ValueError.
        """
        if params.method != self.params.method:
            raise ValueError(f'observer.method cannot change at runtime '
                             f'({self.params.method!r} to {params.method!r}): restart')
        if state_size(params) != self.n:
            raise ValueError('kalman_force_rate_psd_n2_s3 cannot change between 0 and > 0 '
                             'at runtime (it adds or removes the force-rate states): restart')
        fresh = KalmanObserver(params, self.model)
        fresh.x, fresh.p, fresh.linearized_at = self.x, self.p, self.linearized_at
        return fresh

    # -- the discrete model ----------------------------------------------------------

    def predict(self, x: tuple, gamma_m: tuple, dt_s: float) -> tuple:
        """x_k+1 of x_k: plant.step with gamma_m and F = J(q_k)^-T tau_k held; tau walks."""
        force = force_of_joint_torque(self.model, (x[0], x[1]), (x[8], x[9]))
        plant = plant_step(self.model, x[:8], gamma_m, force, dt_s, self.params.substeps)
        if self.n == STATE_SIZE:
            return plant + (x[8], x[9])
        return plant + (x[8] + dt_s * x[10], x[9] + dt_s * x[11], x[10], x[11])

    def transition(self, x: tuple, gamma_m: tuple, dt_s: float) -> tuple:
        """Return (A n x n, B_gamma n x 2) of :meth:`predict` at (x, gamma_m) (central diff.)."""
        a = np.empty((self.n, self.n))
        base = list(x)
        for i, h in enumerate(_STEPS[:self.n]):
            up, down = list(base), list(base)
            up[i] += h
            down[i] -= h
            a[:, i] = (np.subtract(self.predict(tuple(up), gamma_m, dt_s),
                                   self.predict(tuple(down), gamma_m, dt_s))) / (2.0 * h)
        b = np.empty((self.n, 2))
        for j in range(2):
            up, down = list(gamma_m), list(gamma_m)
            up[j] += 1.0
            down[j] -= 1.0
            b[:, j] = np.subtract(self.predict(x, tuple(up), dt_s),
                                  self.predict(x, tuple(down), dt_s)) / 2.0
        return a, b

    def process_noise(self, x: tuple, b_gamma: np.ndarray, dt_s: float) -> np.ndarray:
        """Q of one period: the force random walk at q of x, the held motor torque noise."""
        p = self.params
        q = np.zeros((self.n, self.n))
        j11, j12, j21, j22 = jacobian(self.model, x[0], x[1])
        jac = np.array([[j11, j12], [j21, j22]])
        jtj = jac.T @ jac        # cov(J^T F) = J^T cov(F) J, cov(F) = s I
        q[8:10, 8:10] = p.kalman_force_psd_n2_s * dt_s * jtj
        if self.n > STATE_SIZE:
            s_r = p.kalman_force_rate_psd_n2_s3
            q[8:10, 8:10] += s_r * dt_s ** 3 / 3.0 * jtj
            q[8:10, 10:12] = q[10:12, 8:10] = s_r * dt_s ** 2 / 2.0 * jtj
            q[10:12, 10:12] = s_r * dt_s * jtj
        # a link-side torque d on the motor is gamma = d / N at the rotor
        b_d = b_gamma / np.array([self.model.n1, self.model.n2])
        q += b_d @ b_d.T * (p.kalman_torque_psd_n2m2_s / dt_s)
        return q

    def design(self, dt_s: float) -> None:
        """Steady-state prior P (DARE) and gain L at the linearisation point, for dt_s."""
        x0 = self.linearized_at
        a, b_gamma = self.transition(x0, (0.0, 0.0), dt_s)
        q = self.process_noise(x0, b_gamma, dt_s)
        c, r = self.c, self.r
        # a prescribed degree of stability (Anderson & Moore, Optimal Filtering, 1979,
        # sec. 6.5): the DARE of A / rho, rho = exp(-sigma dt), puts every pole of the
        # error map (I - L C) A inside |z| < rho; sigma = 0 is the plain design
        rho = math.exp(-self.params.kalman_min_decay_1_s * dt_s)
        # scipy here, not at the top: the plant node imports this module (core/simulation)
        # and never designs a filter; scipy.linalg was half of its import
        import scipy.linalg
        prior = scipy.linalg.solve_discrete_are(a.T / rho, c.T, q, r)
        prior = 0.5 * (prior + prior.T)
        self._prior = prior
        self.gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + r)
        self._design_dt_s = dt_s
        self._a0, self._q0 = a, q

    def error_matrix(self) -> np.ndarray:
        """(I - L C) A at the linearisation point: the a-posteriori error's one-step map."""
        return (np.eye(self.n) - self.gain @ self.c) @ self._a0

    # -- one period ------------------------------------------------------------------

    def covariance_update(self, gamma_m: tuple, dt_s: float) -> tuple:
        """
        ekf: return (gain L_k, P_k) of the step from the current estimate and P_k-1.

        The prior A P A^T + Q on the model linearised at the current estimate, the
        Joseph-form update; the first step starts from the steady-state P of the design.
        """
        if self.p is None:
            self.p = self._prior - self.gain @ self.c @ self._prior
        a, b_gamma = self.transition(self.x, gamma_m, dt_s)
        prior = a @ self.p @ a.T + self.process_noise(self.x, b_gamma, dt_s)
        c = self.c
        gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + self.r)
        keep = np.eye(self.n) - gain @ c
        p = keep @ prior @ keep.T + gain @ self.r @ gain.T
        return gain, 0.5 * (p + p.T)

    def step(self, q_m: tuple, qd_m: tuple, gamma_m_applied: tuple, dt_s: float) -> tuple:
        """
        Advance the estimate from t_k-1 to t_k and return the state.

        ``q_m``, ``qd_m``: measurement at t_k; ``gamma_m_applied``: the rotor torque
        held over [t_k-1, t_k), as HighGainObserver.step.
        """
        if self.x is None:
            raise RuntimeError('observer not initialised: call reset() with the first sample')
        if self._design_dt_s != dt_s:
            self.design(dt_s)
        gamma = (float(gamma_m_applied[0]), float(gamma_m_applied[1]))
        predicted = np.array(self.predict(self.x, gamma, dt_s))
        if self.extended:
            gain, self.p = self.covariance_update(gamma, dt_s)
        else:
            gain = self.gain
        y = (q_m[0], q_m[1]) if len(self.c) == 2 else (q_m[0], q_m[1], qd_m[0], qd_m[1])
        innovation = np.array(y) - self.c @ predicted
        self.x = tuple((predicted + gain @ innovation).tolist())
        return self.x

    def estimate(self) -> tuple:
        """Return (q_hat, qd_hat, force_hat), force in base_link axes (N)."""
        x = self.x
        q = (x[0], x[1])
        return q, (x[2], x[3]), force_of_joint_torque(self.model, q, (x[8], x[9]))
