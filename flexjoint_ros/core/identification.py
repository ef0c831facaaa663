"""
Motor-side identification of K, J_m, f_m and f_q per axis from an identification run.

Data: the commanded rotor torque gamma_m and the 12-bit motor position q_m of each
step, nothing link-side (Makarov et al. 2012; Wernholt and Gunnarsson 2006). The run
(core/excitation.py) holds poses with periodic multisine references; over its full
periods the loop is in a periodic steady state.

Measured spectra: per pose, the FFT of each full period of gamma_m and q_m at the
excited lines, averaged over the periods (synchronous averaging). Noise that is not
periodic, the quantization error the loop feeds back into the torque among it,
averages out of both means: no closed-loop correlation bias, unlike an H1 estimate
S_q,gamma / S_gamma,gamma of the same data. The scatter over periods gives each line's
noise level, which weights the fit.

Model: the plant's own Jacobian of eqs. 2-3 (linearization.plant_jacobian) at rest at
the pose, discretised with the torque held over a step (linearization.zero_order_hold):
x_k+1 = Phi x_k + Gamma gamma_k, q_m,k = C x_k, so Q(z) = C (zI - Phi)^-1 Gamma G(z) at
z = exp(j omega dt), exactly the index relation of a recorded step. No second copy of
the dynamics; the link data (lengths, masses) are the model's.

Fit: scipy.optimize.least_squares of the equation error Q_l - G_theta(omega_l) Gamma_l
over every excited line and pose, each residual divided by its noise level, theta the
logs of the eight parameters (positive by construction, relative steps). 95 %
intervals from the residual Jacobian: cov = s^2 (J^T J)^-1, s^2 the residual variance.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy import fft, optimize, stats

from .excitation import Excitation, ExcitationParams
from .linearization import plant_jacobian, zero_order_hold
from .plant import rest_state
from .robot import RobotModel, RobotParams

# The robot.yaml keys identified, two axes each: theta = (K1, K2, Jm1, Jm2, fm1, fm2, fq1, fq2)
PARAMETERS = ('joint_stiffness_nm_per_rad', 'motor_inertias_kg_m2',
              'motor_friction_nms_per_rad', 'joint_friction_nms_per_rad')
# the servo amplifier's full command: gamma_m within +-10 V x K_e (core/fsw.py, the holding
# check): a run that reaches it is not linear and refused
COMMAND_LIMIT_V = 10.0
# a line whose torque does not stand this far above its scatter over periods is not excited
MIN_LINE_SNR = 5.0
# the fit's bounds on log(parameter / start): a factor 4 either way
LOG_BOUND = np.log(4.0)


class IdentificationError(ValueError):
    """Data that cannot be identified: the message is the one line a user is shown."""


def parameter_vector(robot: RobotParams) -> np.ndarray:
    """(K1, K2, Jm1, Jm2, fm1, fm2, fq1, fq2) of ``robot``, SI units."""
    return np.array([v for name in PARAMETERS for v in getattr(robot, name)], dtype=float)


def with_parameters(robot: RobotParams, values) -> RobotParams:
    """``robot`` with the eight identified parameters replaced (order of parameter_vector)."""
    v = [float(x) for x in values]
    return replace(robot, **{name: (v[2 * i], v[2 * i + 1])
                             for i, name in enumerate(PARAMETERS)})


def _continuous(robot: RobotParams, pose: tuple) -> tuple:
    """Return (A, B_gamma) of eqs. 2-3 linearised at rest at ``pose`` (plant_jacobian)."""
    a, b_gamma, _ = plant_jacobian(RobotModel(robot), rest_state(*pose), (0.0, 0.0),
                                   (0.0, 0.0))
    return a, b_gamma


def _frf_of(phi: np.ndarray, gam: np.ndarray, omega_rad_s: np.ndarray,
            dt_s: float) -> np.ndarray:
    """C (zI - Phi)^-1 Gamma at z = exp(j omega dt), C picking q_m: (n, 2, 2)."""
    z = np.exp(1j * np.asarray(omega_rad_s, dtype=float) * dt_s)
    eye = np.eye(phi.shape[0])
    out = np.linalg.solve(z[:, None, None] * eye - phi,
                          np.broadcast_to(gam, (len(z),) + gam.shape))
    return out[:, 4:6, :]


def model_frf(robot: RobotParams, pose: tuple, omega_rad_s: np.ndarray,
              dt_s: float) -> np.ndarray:
    """
    Return the sampled plant response q_m / gamma_m (n, 2, 2) at rest at ``pose``, rad/(N m).

    G(z) = C (zI - Phi)^-1 Gamma of the held-torque discretisation of plant_jacobian
    (eqs. 2-3 linearised), z = exp(j omega dt): entry [i, j] is motor i per torque j.
    """
    phi, gam = zero_order_hold(*_continuous(robot, pose), dt_s)
    return _frf_of(phi, gam, omega_rad_s, dt_s)


@dataclass
class PoseSpectra:
    """The averaged line spectra of one held pose."""

    pose: tuple                 # (q1, q2) rad: the mean measured motor position
    harmonics: np.ndarray       # (m,) harmonic numbers of the excited lines (both axes)
    axis: np.ndarray            # (m,) the axis each line excites (0 or 1)
    omega_rad_s: np.ndarray     # (m,)
    gamma: np.ndarray           # (m, 2) complex: mean torque line, N m
    q_m: np.ndarray             # (m, 2) complex: mean motor position line, rad
    gamma_periods: np.ndarray   # (P, m, 2) each period's lines
    q_m_periods: np.ndarray     # (P, m, 2)


def pose_spectra(q_m: np.ndarray, gamma: np.ndarray, dt_s: float, excitation: Excitation
                 ) -> list:
    """
    Line spectra per pose from step histories q_m, gamma_m (n, 2); IdentificationError if short.

    Each full period is transformed on its own (scipy.fft.rfft, a whole period: the
    lines fall on bins, no window and no leakage) and the periods averaged.
    """
    params = excitation.params
    n_period = int(round(params.period_s / dt_s))
    if abs(n_period * dt_s - params.period_s) > 1e-9 * params.period_s:
        raise IdentificationError(f'excitation.period_s ({params.period_s} s) is not a whole '
                                  f'number of control periods ({dt_s} s)')
    harmonics = np.array(excitation.harmonics[0] + excitation.harmonics[1])
    axis = np.array([0] * len(excitation.harmonics[0]) + [1] * len(excitation.harmonics[1]))
    order = np.argsort(harmonics)
    harmonics, axis = harmonics[order], axis[order]
    out = []
    for _, start_s, periods in excitation.analysed_windows():
        first = int(round(start_s / dt_s))
        last = first + periods * n_period
        if last > len(q_m):
            raise IdentificationError(
                f'the bag ends at {len(q_m) * dt_s:.3f} s, before the periods of pose '
                f'{len(out) + 1} end ({last * dt_s:.3f} s): too short')
        seg_q = q_m[first:last].reshape(periods, n_period, 2)
        seg_g = gamma[first:last].reshape(periods, n_period, 2)
        pose = tuple(float(v) for v in seg_q.reshape(-1, 2).mean(axis=0))
        lines_q = fft.rfft(seg_q, axis=1)[:, harmonics, :] * (2.0 / n_period)
        lines_g = fft.rfft(seg_g, axis=1)[:, harmonics, :] * (2.0 / n_period)
        out.append(PoseSpectra(pose, harmonics, axis, 2.0 * math.pi * harmonics / params.period_s,
                               lines_g.mean(axis=0), lines_q.mean(axis=0), lines_g, lines_q))
    return out


@dataclass
class Identification:
    """The result of :func:`identify`."""

    start: RobotParams           # the model the fit started from (and whose link data it keeps)
    robot: RobotParams           # start with the eight parameters estimated
    values: np.ndarray           # (8,) estimates, order of parameter_vector
    ci95: np.ndarray             # (8, 2) 95 % intervals
    spectra: list                # PoseSpectra per pose
    residual_rms: float          # weighted residual RMS at the estimate (1: noise level)
    start_residual_rms: float    # the same at the start
    n_residuals: int
    iterations: int
    dt_s: float                  # the control period the model was discretised at

    def as_json(self) -> dict:
        """``{"parameters": {NAME: {"value", "ci95"}}, "poses", "fit"}`` (docs/interfaces.md)."""
        params = {name: {'value': [float(self.values[2 * i]), float(self.values[2 * i + 1])],
                         'ci95': [[float(v) for v in self.ci95[2 * i]],
                                  [float(v) for v in self.ci95[2 * i + 1]]]}
                  for i, name in enumerate(PARAMETERS)}
        poses = [{'q_rad': list(s.pose), 'lines': int(len(s.harmonics)),
                  'band_hz': [float(s.omega_rad_s.min() / (2 * math.pi)),
                              float(s.omega_rad_s.max() / (2 * math.pi))]}
                 for s in self.spectra]
        fit = {'residual_rms': self.residual_rms, 'start_residual_rms': self.start_residual_rms,
               'residuals': self.n_residuals, 'iterations': self.iterations}
        return {'parameters': params, 'poses': poses, 'fit': fit}


def _noise_level(spectra: PoseSpectra, frf: np.ndarray, pool: int = 3) -> np.ndarray:
    """
    Return the std (m, 2) of the mean equation error Q - G Gamma per line and motor.

    From its scatter over the periods at the model ``frf``, pooled over the ``pool``
    lines either side (a few periods alone give a variance too noisy to divide by: its
    inverse has no mean at 2 periods); floored at 1e-9 of the line, for noise-free data.
    """
    error = spectra.q_m_periods - np.einsum('lij,plj->pli', frf, spectra.gamma_periods)
    periods = error.shape[0]
    if periods < 2:
        raise IdentificationError('excitation.periods must be >= 2 to measure the noise')
    # the variance of a mean over the periods
    var = error.var(axis=0, ddof=1) / periods
    pooled = np.array([var[max(0, line - pool):line + pool + 1].mean(axis=0)
                       for line in range(len(var))])
    floor = (1e-9 * np.abs(spectra.q_m)) ** 2 + 1e-30
    return np.sqrt(pooled + floor)


class _Fit:
    """The weighted equation error of every line and pose as a function of log(theta)."""

    def __init__(self, start: RobotParams, spectra: list, weights: list, dt_s: float,
                 step: float = 1e-6):
        # weights None: the complex log of predicted / measured line, the robust first stage
        self.start, self.spectra, self.weights, self.dt_s = start, spectra, weights, dt_s
        self.start_values = parameter_vector(start)
        self.step = step

    def _many(self, log_scales: list) -> list:
        """Residual vectors of several parameter sets: one batched expm for all of them."""
        a, b = [], []
        for log_scale in log_scales:
            robot = with_parameters(self.start, self.start_values * np.exp(log_scale))
            for s in self.spectra:
                a_s, b_s = _continuous(robot, s.pose)
                a.append(a_s)
                b.append(b_s)
        phi, gam = zero_order_hold(np.array(a), np.array(b), self.dt_s)
        out = []
        index = 0
        for _ in log_scales:
            parts = []
            for k, s in enumerate(self.spectra):
                frf = _frf_of(phi[index], gam[index], s.omega_rad_s, self.dt_s)
                index += 1
                predicted = np.einsum('lij,lj->li', frf, s.gamma)
                if self.weights is None:
                    # the excited motor of each line (the other's line may be ~0), its log
                    # error weighted down where the line is not above its noise
                    lines = np.arange(len(s.axis))
                    measured = s.q_m[lines, s.axis]
                    scatter = s.q_m_periods[:, lines, s.axis].std(axis=0) / np.sqrt(
                        s.q_m_periods.shape[0])
                    snr = np.abs(measured) / (scatter + 1e-300)
                    error = np.log(predicted[lines, s.axis] / measured) * (snr / (snr + 10.0))
                else:
                    error = (s.q_m - predicted) / self.weights[k]
                parts.append(error.real.ravel())
                parts.append(error.imag.ravel())
            out.append(np.concatenate(parts))
        return out

    def residuals(self, log_scale: np.ndarray) -> np.ndarray:
        return self._many([log_scale])[0]

    def jacobian(self, log_scale: np.ndarray) -> np.ndarray:
        """Central differences in log(theta): relative steps, one batched expm."""
        steps = []
        for i in range(len(log_scale)):
            for sign in (1.0, -1.0):
                moved = np.array(log_scale, dtype=float)
                moved[i] += sign * self.step
                steps.append(moved)
        ends = self._many(steps)
        return np.stack([(ends[2 * i] - ends[2 * i + 1]) / (2 * self.step)
                         for i in range(len(log_scale))], axis=1)


def check_run(q_m: np.ndarray, gamma: np.ndarray, dt_s: float, excitation: Excitation,
              robot: RobotParams, spectra: list = None) -> list:
    """
    Refuse data that cannot be identified (IdentificationError, one line); return spectra.

    Saturated: a torque at the amplifier's full command; unexcited: a pose whose
    torque lines do not stand MIN_LINE_SNR above their scatter over periods, or whose
    band misses a joint resonance of the starting model.
    """
    if not excitation.active:
        raise IdentificationError('not an identification run (excitation.enabled is false)')
    limit = COMMAND_LIMIT_V * np.array(robot.torque_constants_nm_per_v)
    # over the analysed periods: a move between poses may touch the limit, the fit reads
    # only the periods (a saturated period is not linear)
    n_period = int(round(excitation.params.period_s / dt_s))
    analysed = [gamma[int(round(start_s / dt_s)):int(round(start_s / dt_s)) + n * n_period]
                for _, start_s, n in excitation.analysed_windows()]
    peak = np.abs(np.concatenate(analysed)).max(axis=0) if sum(map(len, analysed)) else \
        np.zeros(2)
    for axis in range(2):
        if peak[axis] >= limit[axis]:
            raise IdentificationError(
                f'saturated: axis {axis + 1} torque reaches {peak[axis]:.3g} N m, the '
                f'amplifier limit is {limit[axis]:.3g} N m ({COMMAND_LIMIT_V:g} V x K_e)')
    spectra = spectra or pose_spectra(q_m, gamma, dt_s, excitation)
    model = RobotModel(robot)
    for index, s in enumerate(spectra):
        for axis in range(2):
            mine = s.axis == axis
            line = np.abs(s.gamma[mine, axis])
            scatter = s.gamma_periods[:, mine, axis].std(axis=0) + 1e-300
            snr = line / scatter
            if not np.median(snr) >= MIN_LINE_SNR or not line.max() > 0.0:
                raise IdentificationError(
                    f'no excitation: pose {index + 1}, axis {axis + 1}: torque lines stand '
                    f'{np.median(snr):.3g} (median) above their noise, {MIN_LINE_SNR:g} needed')
        a, _, _ = plant_jacobian(model, rest_state(*s.pose), (0.0, 0.0), (0.0, 0.0))
        modes = np.abs(np.linalg.eigvals(a).imag)
        top = modes.max() / (2 * math.pi)
        band = s.omega_rad_s.max() / (2 * math.pi)
        if band < 1.2 * top:
            raise IdentificationError(
                f'no excitation in the band: pose {index + 1} is excited up to {band:.3g} Hz, '
                f'below 1.2 x its highest joint resonance ({top:.3g} Hz)')
    return spectra


def identify(q_m: np.ndarray, gamma: np.ndarray, dt_s: float, params: ExcitationParams,
             start: RobotParams) -> Identification:
    """
    Estimate K, J_m, f_m, f_q per axis from motor position and torque histories (n, 2).

    ``q_m``: the encoder's motor position of each step; ``gamma``: the rotor torque
    commanded at that step; ``start``: the model the fit starts from (Table 1).
    """
    q_m = np.asarray(q_m, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    if q_m.shape != gamma.shape or q_m.ndim != 2 or q_m.shape[1] != 2:
        raise IdentificationError(f'q_m and gamma must both be (n, 2), got {q_m.shape} and '
                                  f'{gamma.shape}')
    if not (np.isfinite(q_m).all() and np.isfinite(gamma).all()):
        raise IdentificationError('q_m or gamma holds a NaN or an infinity')
    excitation = Excitation(params)
    spectra = check_run(q_m, gamma, dt_s, excitation, start)
    start_values = parameter_vector(start)
    theta = np.zeros(len(start_values))
    iterations = 0
    # stage 0: the complex log of predicted / measured motor line, whose landscape has no
    # cliffs at resonances shifted by a model 30 % off (the noise-weighted error of such a
    # start falls into a local minimum); then twice weighted by the scatter at the current
    # model, the stage-0 fit's and the final one's
    for stage in range(3):
        robot = with_parameters(start, start_values * np.exp(theta))
        weights = None if stage == 0 else [
            _noise_level(s, model_frf(robot, s.pose, s.omega_rad_s, dt_s)) for s in spectra]
        problem = _Fit(start, spectra, weights, dt_s)
        if stage == 1:
            start_rms = float(np.sqrt(np.mean(problem.residuals(np.zeros_like(theta)) ** 2)))
        # bounded: a weakly seen friction (f_m2 N2^2 is 1.6 % of axis 2's damping) must not
        # run off to zero, where its log has no gradient and drags the others along
        fit = optimize.least_squares(problem.residuals, theta, jac=problem.jacobian,
                                     method='trf', bounds=(-LOG_BOUND, LOG_BOUND),
                                     x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        theta = fit.x
        iterations += int(fit.nfev)
    residual = fit.fun
    dof = max(len(residual) - len(theta), 1)
    s2 = float(residual @ residual) / dof
    jac = fit.jac
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    values = start_values * np.exp(theta)
    z = stats.norm.ppf(0.975)
    # a log-normal interval: the fit is in log(parameter), where the residual is near linear
    ci95 = np.stack([values * np.exp(-z * sigma), values * np.exp(z * sigma)], axis=1)
    return Identification(start=start, robot=with_parameters(start, values), values=values,
                          ci95=ci95, spectra=spectra, residual_rms=float(np.sqrt(s2)),
                          start_residual_rms=start_rms, n_residuals=len(residual),
                          iterations=iterations, dt_s=dt_s)
