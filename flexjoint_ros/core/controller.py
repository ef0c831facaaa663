"""
Cascade axis controllers of Fig. 6: PI velocity loop inside a PID position loop.

Reading of eqs. 37-38 that reproduces every printed gain (docs/paper_corrections.md):

- velocity loop on the rotor speed omega = N qd_m, in I-P form (integral on the
  speed error, proportional on the measured speed), output v in V, torque
  gamma_m = K_e v. Its closed loop is omega_01^2 / (s^2 + 2 xi omega_01 s +
  omega_01^2): eq. 37 places both poles at omega_01 with damping xi (xi = 0.8
  reproduces K_p1 = 3.93 and K_p2 = 2.67);
- position PID on the motor position, output the rotor-speed reference
      omega_ref = K_pp N e + K_dp N de/dt + K_ip integral(e dt),   e = q_ref - q_m,
  i.e. P and D act on the rotor-angle error N e while the integrator runs on the
  gear-output error e, which is why K_ip carries N in eq. 38 and K_pp does not.
  In rotor units the gains are (K_pp, K_dp, K_ip / N) and the loop's
  characteristic polynomial is s^4 + 2 xi omega_01 s^3 + 6 omega_1^2 s^2 +
  4 omega_1^3 s + omega_1^4: eq. 38 matches (s + omega_1)^4 in all but the s^3
  term, so its four poles have geometric mean omega_1 exactly.

Both loops are discrete at the control period (integrators by backward Euler);
the test measures the bandwidths from simulated responses.

A speed feedforward (off by default, the paper has none): the rotor-speed reference
gets the motor reference's own speed, omega_ref += N qd_m,ref. Without it the
position integrator carries the rotor speed, so a reference that accelerates needs
the error that winds it, d/dt(K_ip int e) = N qdd: e = N qdd / K_ip = qdd omega_01^2 /
omega_1^4, 2.8e-5 rad in the path's final deceleration (1.1 rad/s^2), the tool error
that outlasts the cut. With it the integrator holds only the I-P loop's speed offset,
and a constant acceleration leaves no steady error (test_controller.py).

A real amplifier (off by default): its output is limited to +-V_max, so
the torque to +-K_e V_max per axis; while it is limited, neither integrator takes a
step that would push further into the limit (conditional integration: the classic
anti-windup of a cascade, the outer loop held when the inner one saturates). And the
torque computed from the measurement of step k may be applied from step k+1
(:class:`ComputationDelay`).
"""

from dataclasses import dataclass
import math

from . import validation as check


def velocity_loop_gains(omega_01: float, xi: float, motor_inertia: float,
                        torque_constant: float, motor_friction: float) -> tuple:
    """Eq. 37: (K_i, K_p) of the PI velocity loop for bandwidth ``omega_01`` (rad/s)."""
    k_i = omega_01 ** 2 * motor_inertia / torque_constant
    k_p = (2.0 * xi * omega_01 * motor_inertia - motor_friction) / torque_constant
    return k_i, k_p


def position_loop_gains(omega_1: float, omega_01: float, gear_ratio: float) -> tuple:
    """Eq. 38: (K_ip, K_pp, K_dp) of the PID position loop for bandwidth ``omega_1`` (rad/s)."""
    k_ip = gear_ratio * omega_1 ** 4 / omega_01 ** 2
    k_dp = 6.0 * omega_1 ** 2 / omega_01 ** 2 - 1.0
    k_pp = 4.0 * omega_1 ** 3 / omega_01 ** 2
    return k_ip, k_pp, k_dp


@dataclass(frozen=True)
class ControllerParams(check.ParameterGroup):
    """Bandwidth targets of both loops per axis; each field is a ROS parameter."""

    velocity_bandwidth_rad_s: tuple = check.param(
        (1800.0, 1800.0), 'omega_01: velocity-loop bandwidth per axis (eq. 37)', 'rad/s',
        above=0.0)
    position_bandwidth_rad_s: tuple = check.param(
        (600.0, 600.0), 'omega_1: position-loop bandwidth per axis (eq. 38), below omega_01',
        'rad/s', above=0.0)
    velocity_damping_ratio: tuple = check.param(
        (0.8, 0.8), 'xi: velocity-loop damping ratio per axis (eq. 37)', above=0.0)
    voltage_limit_v: tuple = check.param(
        (0.0, 0.0), 'amplifier output limit +-V per axis (torque limit K_e V, with '
        'anti-windup); 0: no limit (the paper)', 'V', minimum=0.0)
    speed_feedforward: bool = check.param(
        False, 'add the motor reference speed N qd_m,ref to the rotor-speed reference (no '
        'tracking error from the reference acceleration); false: the paper cascade')

    def validate(self) -> 'ControllerParams':
        """Raise ValueError naming the first bad field."""
        w0 = check.pair('velocity_bandwidth_rad_s', self.velocity_bandwidth_rad_s, positive=True)
        w1 = check.pair('position_bandwidth_rad_s', self.position_bandwidth_rad_s, positive=True)
        check.pair('velocity_damping_ratio', self.velocity_damping_ratio, positive=True)
        check.pair('voltage_limit_v', self.voltage_limit_v, nonnegative=True)
        if not isinstance(self.speed_feedforward, bool):
            raise ValueError(f'speed_feedforward must be true or false, got '
                             f'{self.speed_feedforward!r}')
        for axis in range(2):
            if w1[axis] >= w0[axis]:
                raise ValueError(
                    'position_bandwidth_rad_s must be below velocity_bandwidth_rad_s '
                    f'(axis {axis + 1}: {w1[axis]} >= {w0[axis]})')
        return self


@dataclass(frozen=True)
class AxisGains:
    """Gains of one axis, in the paper's units (eqs. 37-38)."""

    k_i: float
    k_p: float
    k_ip: float
    k_pp: float
    k_dp: float


def gains_from_bandwidths(params: ControllerParams, robot) -> tuple:
    """Both axes' :class:`AxisGains` from the bandwidths and the Table 1 motor data."""
    params.validate()
    out = []
    for axis in range(2):
        w0 = params.velocity_bandwidth_rad_s[axis]
        k_i, k_p = velocity_loop_gains(
            w0, params.velocity_damping_ratio[axis], robot.motor_inertias_kg_m2[axis],
            robot.torque_constants_nm_per_v[axis], robot.motor_friction_nms_per_rad[axis])
        k_ip, k_pp, k_dp = position_loop_gains(
            params.position_bandwidth_rad_s[axis], w0, robot.gear_ratios[axis])
        out.append(AxisGains(k_i, k_p, k_ip, k_pp, k_dp))
    return tuple(out)


def torque_limits(params: ControllerParams, robot) -> tuple:
    """Rotor torque limit per axis, N m: K_e V_max (0: no limit)."""
    return tuple(params.voltage_limit_v[axis] * robot.torque_constants_nm_per_v[axis]
                 for axis in range(2))


class CascadeController:
    """
    Both axes' cascades; state is the two integrators of each axis.

    ``step`` takes the joint references and the encoder's measurement of step k
    and returns the rotor torques gamma_m (N m) to hold over [t_k, t_k+1).
    """

    def __init__(self, gains: tuple, gear_ratios: tuple, torque_constants: tuple,
                 torque_limits: tuple = (0.0, 0.0), speed_feedforward: bool = False):
        if len(gains) != 2:
            raise ValueError(f'gains must hold 2 axes, got {len(gains)}')
        self.gains = tuple(gains)
        self.gear_ratios = check.pair('gear_ratios', gear_ratios, positive=True)
        self.torque_constants = check.pair('torque_constants', torque_constants, positive=True)
        self.set_torque_limits(torque_limits)
        self.set_speed_feedforward(speed_feedforward)
        self.reset()

    def set_speed_feedforward(self, on: bool) -> None:
        """Add N qd_m,ref to the rotor-speed reference (``on``) from the next step."""
        if not isinstance(on, bool):
            raise ValueError(f'speed_feedforward must be true or false, got {on!r}')
        self.speed_feedforward = on

    def set_torque_limits(self, torque_limits: tuple) -> None:
        """Limit |gamma_m| per axis to ``torque_limits`` (N m; 0: no limit) from the next step."""
        self.torque_limits = check.pair('torque_limits', torque_limits, nonnegative=True)

    def reset(self) -> None:
        """Zero both integrators of both axes."""
        self.position_integral = [0.0, 0.0]
        self.velocity_integral = [0.0, 0.0]

    def set_gains(self, gains: tuple) -> None:
        """Replace the gains; the integrators keep their state (bumpless enough for tuning)."""
        if len(gains) != 2:
            raise ValueError(f'gains must hold 2 axes, got {len(gains)}')
        self.gains = tuple(gains)

    def position_loop(self, axis: int, error_rad: float, error_rate_rad_s: float,
                      dt_s: float) -> float:
        """Eq. 38's PID: rotor-speed reference (rad/s) from the gear-output position error."""
        g = self.gains[axis]
        n = self.gear_ratios[axis]
        self.position_integral[axis] += error_rad * dt_s
        return (g.k_pp * n * error_rad + g.k_dp * n * error_rate_rad_s
                + g.k_ip * self.position_integral[axis])

    def velocity_loop(self, axis: int, omega_ref_rad_s: float, omega_rad_s: float,
                      dt_s: float) -> float:
        """Eq. 37's PI in I-P form: rotor torque gamma_m (N m) from the rotor-speed error."""
        g = self.gains[axis]
        self.velocity_integral[axis] += (omega_ref_rad_s - omega_rad_s) * dt_s
        volts = g.k_i * self.velocity_integral[axis] - g.k_p * omega_rad_s
        return self.torque_constants[axis] * volts

    def step(self, q_ref: tuple, qd_ref: tuple, q_m: tuple, qd_m: tuple, dt_s: float,
             feedforward_speed: tuple = None) -> tuple:
        """
        Both loops of both axes for one period: return gamma_m (N m) per axis.

        ``feedforward_speed`` (rad/s per joint, default ``qd_ref``): the speed the speed
        feedforward adds, N times, when it is on. The corrected loop gives the link
        reference's, a known function of time: the motor reference's speed also holds the
        rate of the filtered force estimate, a path from the observer that, N times
        amplified, moved the loop's poles and drove the amplifier into its 10 V limit
        (docs/decisions.md).
        """
        if feedforward_speed is None:
            feedforward_speed = qd_ref
        out = [0.0, 0.0]
        for axis in range(2):
            error = q_ref[axis] - q_m[axis]
            omega_ref = self.position_loop(axis, error, qd_ref[axis] - qd_m[axis], dt_s)
            if self.speed_feedforward:
                omega_ref += self.gear_ratios[axis] * feedforward_speed[axis]
            omega = self.gear_ratios[axis] * qd_m[axis]
            out[axis] = self.velocity_loop(axis, omega_ref, omega, dt_s)
            limit = self.torque_limits[axis]
            if limit > 0.0 and abs(out[axis]) > limit:
                out[axis] = self._saturate(axis, out[axis], error, omega_ref - omega, dt_s)
        return (out[0], out[1])

    def _saturate(self, axis: int, gamma: float, error_rad: float, speed_error_rad_s: float,
                  dt_s: float) -> float:
        """
        Anti-windup: return the limited torque; undo the integrations that push further out.

        Both integrators raise the torque with their input's sign (k_ip, k_i > 0), so an
        input of the saturated torque's sign would only wind them up.
        """
        sign = math.copysign(1.0, gamma)
        if speed_error_rad_s * sign > 0.0:
            self.velocity_integral[axis] -= speed_error_rad_s * dt_s
        if error_rad * sign > 0.0:
            self.position_integral[axis] -= error_rad * dt_s
        return sign * self.torque_limits[axis]


class ComputationDelay:
    """
    A computation delay of ``steps`` (0 or 1) control periods between measurement and torque.

    ``push(gamma)`` takes the torque computed from the measurement of step k and returns
    the one to apply over [t_k, t_k+1): the same (0 steps) or that of step k-1 (1 step;
    zero at step 0, the amplifier's output before the first computation).
    """

    def __init__(self, steps: int):
        if steps not in (0, 1) or isinstance(steps, bool):
            raise ValueError(f'computation_delay_steps must be 0 or 1, got {steps!r}')
        self.steps = steps
        self.reset()

    def reset(self) -> None:
        """Nothing computed yet: the torque pending for the next step is zero."""
        self.pending = (0.0, 0.0)

    def push(self, gamma: tuple) -> tuple:
        """Return the torque to apply this step, given the one computed this step."""
        if self.steps == 0:
            return gamma
        applied, self.pending = self.pending, gamma
        return applied
