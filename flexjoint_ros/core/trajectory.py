"""
Tool-centre reference: a straight line traversed with smooth speed ramps.

The speed rises from 0 to ``speed_m_s`` over ``ramp_s`` with the quintic
smoothstep 10 tau^3 - 15 tau^4 + 6 tau^5 (acceleration and jerk continuous and
zero at both ends), cruises, and falls symmetrically, with a dwell at rest
before and after. Joint references follow by inverse kinematics and
qd_ref = J^-1 pd_ref.
"""

from dataclasses import dataclass
import math

from . import validation as check
from .robot import inverse_kinematics, jacobian, jacobian_rate_times, RobotModel, solve_jacobian


@dataclass(frozen=True)
class LinePath(check.ParameterGroup):
    """Straight tool line; each field is a scenario parameter."""

    line_origin_m: tuple = check.param((0.45, -0.26), 'start of the tool line in base_link',
                                       'm')
    line_direction: tuple = check.param((0.0, 1.0), 'unit feed direction of the tool line in '
                                        'base_link')
    length_m: float = check.param(0.52, 'length of the tool line, at least speed_m_s * ramp_s',
                                  'm', above=0.0)
    speed_m_s: float = check.param(0.06, 'feed speed along the line', 'm/s', above=0.0)
    ramp_s: float = check.param(0.25, 'duration of each quintic speed ramp', 's', above=0.0)
    dwell_s: float = check.param(0.05, 'time at rest before and after the line', 's',
                                 minimum=0.0)
    elbow: int = check.param(1, '+1: q2 > 0, -1: q2 < 0', minimum=-1, maximum=1, step=2)

    def validate(self) -> 'LinePath':
        check.pair('line_origin_m', self.line_origin_m)
        d = check.pair('line_direction', self.line_direction)
        if abs(math.hypot(*d) - 1.0) > 1e-9:
            raise ValueError(f'line_direction must be a unit vector, got {self.line_direction!r}')
        length = check.scalar('length_m', self.length_m, positive=True)
        speed = check.scalar('speed_m_s', self.speed_m_s, positive=True)
        ramp = check.scalar('ramp_s', self.ramp_s, positive=True)
        check.scalar('dwell_s', self.dwell_s, nonnegative=True)
        if self.elbow not in (1, -1):
            raise ValueError(f'elbow must be +1 or -1, got {self.elbow!r}')
        if speed * ramp > length:
            raise ValueError(f'length_m ({length}) is shorter than the two ramps cover '
                             f'(speed_m_s * ramp_s = {speed * ramp})')
        return self

    @property
    def cruise_s(self) -> float:
        """Time at constant speed; each ramp covers speed * ramp / 2."""
        return (self.length_m - self.speed_m_s * self.ramp_s) / self.speed_m_s

    @property
    def duration_s(self) -> float:
        """Dwell, ramp, cruise, ramp, dwell."""
        return 2.0 * self.dwell_s + 2.0 * self.ramp_s + self.cruise_s

    def arc_length(self, t_s: float) -> tuple:
        """Distance s (m), speed (m/s) and acceleration (m/s^2) along the line at ``t_s``."""
        v, tr = self.speed_m_s, self.ramp_s
        t = t_s - self.dwell_s
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < tr:
            tau = t / tr
            s = v * tr * tau ** 4 * (2.5 - 3.0 * tau + tau * tau)
            sd = v * tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
            sdd = v / tr * 30.0 * tau * tau * (1.0 - tau) ** 2
            return s, sd, sdd
        t -= tr
        if t < self.cruise_s:
            return 0.5 * v * tr + v * t, v, 0.0
        t -= self.cruise_s
        if t < tr:
            tau = t / tr
            # mirror image of the ramp-up, run backwards from the end of the line
            up = 1.0 - tau
            s = self.length_m - v * tr * up ** 4 * (2.5 - 3.0 * up + up * up)
            sd = v * up ** 3 * (10.0 - 15.0 * up + 6.0 * up * up)
            sdd = -v / tr * 30.0 * up * up * (1.0 - up) ** 2
            return s, sd, sdd
        return self.length_m, 0.0, 0.0

    def tool_reference(self, t_s: float) -> tuple:
        """Desired tool centre ((x, y) m, (xd, yd) m/s) at ``t_s``."""
        s, sd, _ = self.arc_length(t_s)
        (x0, y0), (ex, ey) = self.line_origin_m, self.line_direction
        return (x0 + s * ex, y0 + s * ey), (sd * ex, sd * ey)


def joint_reference(model: RobotModel, path: LinePath, t_s: float) -> tuple:
    """Joint references (q_ref, qd_ref) at ``t_s`` by inverse kinematics of the tool line."""
    (x, y), (xd, yd) = path.tool_reference(t_s)
    q1, q2 = inverse_kinematics(model, x, y, path.elbow)
    return (q1, q2), solve_jacobian(jacobian(model, q1, q2), xd, yd)


def joint_reference_with_acceleration(model: RobotModel, path: LinePath, t_s: float) -> tuple:
    """
    (q_ref, qd_ref, qdd_ref) at ``t_s``: qdd = J^-1 (a - Jdot qd), from the line's acceleration.

    q_ref and qd_ref are those of :func:`joint_reference`, bit for bit.
    """
    q, qd = joint_reference(model, path, t_s)
    _, _, sdd = path.arc_length(t_s)
    ex, ey = path.line_direction
    q1, q2 = q
    jdx, jdy = jacobian_rate_times(model, q, qd)
    ax, ay = sdd * ex - jdx, sdd * ey - jdy
    return q, qd, solve_jacobian(jacobian(model, q1, q2), ax, ay)
