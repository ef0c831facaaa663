"""
Observer-based tool-path correction: the motor references that put the link on its path.

The paper's cascade (eqs. 37-38) servoes the motor side, so the link, and the
tool, lag by the joint deflection of eq. 2 solved for q_m at q = q_ref:

    q_m,ref = q_ref + K^-1 [D(q_ref) qdd_ref + H(q_ref, qd_ref) + f_q qd_ref
                            + J(q_ref)^T F]                                    (C1)

The bracket's first three terms are the rigid-body inverse dynamics of the
reference (known in advance, noise-free); the last is the process load, known
only through an estimate. The correction feeds (C1) forward with F the
observer's estimate F_hat (``estimated``) or, as an upper bound for
comparison, the true force (``truth``), through a first-order low-pass of
bandwidth ``force_filter_rad_s``:

    F_f,k = F_f,k-1 + (1 - exp(-w_f dt)) (F_k - F_f,k-1)                       (C2)

and with the velocity reference consistent with the corrected position,
qd_m,ref = qd_ref + d/dt of the offset (central difference of the reference's
part, the filter's own increment for the force part). Why these choices, and
the closed-loop eigenvalues with the correction in: docs/observer_control.md.
The filter trades the estimate's noise (and the loop through the process
force, whose cut depends on the tool position) against lag at tool entry.

Switching the mode at runtime is bumpless: the offset is scaled by a blend
factor that ramps over ``blend_s`` (0 -> 1 when a correction is switched on,
1 -> 0 with the filter held when it is switched off), so the motor reference
moves by at most offset * dt / blend_s per step instead of jumping.
"""

from dataclasses import dataclass, fields
import math

from . import validation as check
from .encoder import SPEED_SOURCES
from .observer import METHODS as ESTIMATORS
from .robot import inverse_dynamics, jacobian_transpose_times, RobotModel
from .trajectory import joint_reference_with_acceleration

CORRECTION_MODES = ('none', 'estimated', 'truth')
# Central-difference step for the rate of the reference's deflection, s: the reference is
# a smooth known function of time (quintic ramps), so this is no differentiation of data.
_RATE_STEP_S = 1e-5


@dataclass(frozen=True)
class CorrectionParams:
    """The tool-path correction of the axis controller; each field is a ROS parameter."""

    mode: str = check.param('none', 'tool-path correction: none (the paper loop) | estimated '
                            '(from the observer) | truth (from the true force: an upper bound '
                            'for comparison)')
    force_filter_rad_s: float = check.param(
        200.0, 'first-order low-pass on the fed-forward force (eq. C2)', 'rad/s', above=0.0)
    blend_s: float = check.param(
        0.05, 'ramp time of a correction switched on or off at runtime (bumpless)', 's',
        above=0.0)
    inverse_dynamics: bool = check.param(
        True, 'feed the rigid-body inverse dynamics of the reference forward too')
    force_limit_n: float = check.param(
        1000.0, 'the fed-forward force is limited to this norm (as F_m bounds eq. 32)', 'N',
        above=0.0)
    kalman_force_filter_rad_s: float = check.param(
        35.0, 'the low-pass of eq. C2 in mode estimated when the estimate comes from kalman or '
        'ekf (their force estimate lags near the joint modes: docs/observer_control.md)',
        'rad/s', above=0.0)
    estimator: str = check.param(
        'hgo', 'the estimator behind mode estimated (observer.method; the commands set it '
        "from the observer's): hgo | kalman | ekf; start only")
    speed_source: str = check.param(
        'exact', "the motor speed the estimator gets (the encoder's speed_source; the "
        'commands set it): exact | finite_difference; start only')

    def validate(self) -> 'CorrectionParams':
        """Raise ValueError naming the first bad field."""
        check.choice('mode', self.mode, CORRECTION_MODES)
        check.scalar('force_filter_rad_s', self.force_filter_rad_s, positive=True)
        check.scalar('blend_s', self.blend_s, positive=True)
        check.scalar('force_limit_n', self.force_limit_n, positive=True)
        check.scalar('kalman_force_filter_rad_s', self.kalman_force_filter_rad_s,
                     positive=True)
        check.choice('estimator', self.estimator, ESTIMATORS)
        check.choice('speed_source', self.speed_source, SPEED_SOURCES)
        refused = refusal(self.mode, self.estimator, self.speed_source)
        if refused:
            raise ValueError(refused)
        if not isinstance(self.inverse_dynamics, bool):
            raise ValueError(f'inverse_dynamics must be true or false, got '
                             f'{self.inverse_dynamics!r}')
        return self

    @classmethod
    def from_dict(cls, values: dict) -> 'CorrectionParams':
        names = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in values.items() if k in names}
        for key in ('force_filter_rad_s', 'blend_s', 'force_limit_n',
                    'kalman_force_filter_rad_s'):
            if key in kwargs and isinstance(kwargs[key], (int, float)) \
                    and not isinstance(kwargs[key], bool):
                kwargs[key] = float(kwargs[key])
        return cls(**kwargs).validate()

    @property
    def filter_rad_s(self) -> float:
        """w_f of eq. C2: the Kalman filters' bandwidth for their estimate, else the default."""
        if self.mode == 'estimated' and self.estimator in ('kalman', 'ekf'):
            return self.kalman_force_filter_rad_s
        return self.force_filter_rad_s

    @property
    def needs_force(self) -> bool:
        """Whether the controller must wait for a force (estimate or truth) each step."""
        return self.mode != 'none'


def refusal(mode: str, estimator: str, speed_source: str) -> str:
    """
    Return why a correction cannot be stable or useful with this estimate, '' if it can.

    The hgo on the encoder alone (speed by backward differences) differentiates the
    speed's count steps: its force estimate is off by 2.6e4 N (docs/estimators.md), and
    fed forward it makes the tool error worse than no correction (docs/results.md,
    Stability of every estimator with every correction).
    """
    if mode == 'estimated' and estimator == 'hgo' and speed_source == 'finite_difference':
        return ('correction.mode estimated with observer.method hgo on the encoder alone '
                "(speed_source finite_difference): the hgo differentiates the speed's "
                'count steps, its force is off by 2.6e4 N and the correction makes the tool '
                'worse than none; use observer.method kalman or a measured speed')
    return ''


def link_deflection(model: RobotModel, q: tuple, qd: tuple, qdd: tuple, force: tuple,
                    with_dynamics: bool = True) -> tuple:
    """
    (C1): the joint deflection q_m - q that holds the link on (q, qd, qdd) under F, rad.

    ``force`` in N in base_link axes (the force the robot applies, eq. 2);
    ``with_dynamics`` False keeps only the process load K^-1 J^T F.
    """
    tau_f = jacobian_transpose_times(model, q, force)
    if with_dynamics:
        tau_d = inverse_dynamics(model, q, qd, qdd)
        tau_f = (tau_f[0] + tau_d[0], tau_f[1] + tau_d[1])
    return tau_f[0] / model.k1, tau_f[1] / model.k2


class PathCorrection:
    """
    State of the correction: the filtered force and the blend factor.

    ``references(t_s, force, dt_s)`` returns the corrected motor references
    (q_m,ref, qd_m,ref) for step t_s and the link references (q_ref, qd_ref);
    ``force`` is the mode's force of the same step (None when the mode is
    ``none``: the filter then holds).
    """

    def __init__(self, params: CorrectionParams, model: RobotModel, path):
        self.model = model
        self.path = path
        self.params = params.validate()
        self.reset()

    def reset(self) -> None:
        """No force seen yet; a correction configured at start applies from step 0."""
        self.force_filtered = None
        self.blend = 1.0 if self.params.needs_force else 0.0

    def set_params(self, params: CorrectionParams) -> None:
        """Take new parameters from the next step; a mode change ramps over blend_s."""
        self.params = params.validate()

    def check_runtime(self, params: CorrectionParams) -> None:
        """Raise ValueError for a change of the start-only fields (estimator, speed_source)."""
        for name in ('estimator', 'speed_source'):
            if getattr(params, name) != getattr(self.params, name):
                raise ValueError(f'correction.{name} cannot change at runtime (it names '
                                 f'what the estimate is made from): restart')

    @property
    def active(self) -> bool:
        """Whether the references differ from the paper's loop at all."""
        return self.blend > 0.0 or self.params.needs_force

    def filter_force(self, force: tuple, dt_s: float) -> tuple:
        """
        (C2) one step of the first-order filter; return its increment per second.

        The input is first limited in norm to ``force_limit_n`` (as eq. 32 bounds the
        observer's force by F_m): an estimate gone wild cannot drive the motors away.
        """
        norm = math.hypot(force[0], force[1])
        if norm > self.params.force_limit_n:
            scale = self.params.force_limit_n / norm
            force = (force[0] * scale, force[1] * scale)
        if self.force_filtered is None:
            self.force_filtered = (float(force[0]), float(force[1]))
            return 0.0, 0.0
        alpha = -math.expm1(-self.params.filter_rad_s * dt_s)
        f0, f1 = self.force_filtered
        d0, d1 = alpha * (force[0] - f0), alpha * (force[1] - f1)
        self.force_filtered = (f0 + d0, f1 + d1)
        return d0 / dt_s, d1 / dt_s

    def _deflection_at(self, t_s: float, force: tuple) -> tuple:
        q, qd, qdd = joint_reference_with_acceleration(self.model, self.path, t_s)
        return link_deflection(self.model, q, qd, qdd, force, self.params.inverse_dynamics)

    def references(self, t_s: float, force, dt_s: float) -> tuple:
        """Return (q_m_ref, qd_m_ref, q_ref, qd_ref) of step ``t_s`` (rad, rad/s)."""
        q_ref, qd_ref, qdd_ref = joint_reference_with_acceleration(self.model, self.path, t_s)
        params = self.params
        target = 1.0 if params.needs_force else 0.0
        step = dt_s / params.blend_s
        blend_rate = 0.0
        if self.blend < target:
            blend_rate = min(step, target - self.blend) / dt_s
        elif self.blend > target:
            blend_rate = -min(step, self.blend - target) / dt_s
        self.blend += blend_rate * dt_s
        force_rate = (0.0, 0.0)
        if force is not None and params.needs_force:
            force_rate = self.filter_force(force, dt_s)
        if self.blend == 0.0:
            return q_ref, qd_ref, q_ref, qd_ref
        held = self.force_filtered or (0.0, 0.0)
        offset = link_deflection(self.model, q_ref, qd_ref, qdd_ref, held,
                                 params.inverse_dynamics)
        # d/dt of the offset: the reference moves (central difference at the held force),
        # and the filtered force changes (its own increment: no noise is differentiated)
        ahead = self._deflection_at(t_s + _RATE_STEP_S, held)
        behind = self._deflection_at(t_s - _RATE_STEP_S, held)
        load_rate = link_deflection(self.model, q_ref, qd_ref, qdd_ref, force_rate, False)
        rate = ((ahead[0] - behind[0]) / (2.0 * _RATE_STEP_S) + load_rate[0],
                (ahead[1] - behind[1]) / (2.0 * _RATE_STEP_S) + load_rate[1])
        b = self.blend
        return ((q_ref[0] + b * offset[0], q_ref[1] + b * offset[1]),
                (qd_ref[0] + b * rate[0] + blend_rate * offset[0],
                 qd_ref[1] + b * rate[1] + blend_rate * offset[1]),
                q_ref, qd_ref)
