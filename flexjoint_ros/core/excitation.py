"""
Identification run: the arm holds a few poses, its motor references excited by multisines.

Why the reference and not the torque: the position loop stays closed, as on a real
robot (an open-loop torque excitation lets the arm drift off its pose under friction
and quantization), and the excitation level is set in radians of motor motion, which
is what bounds the joint deflection. The torque the loop puts out is what the
identification reads (tools: ``flexjoint identify``); the reference is not used.

Timeline, per pose i = 0 .. n-1, each ``segment_s`` long:
- ``move_s``: a quintic joint-space move from pose i-1 (pose 0 for i = 0: at rest);
- one fade-in period (raised cosine 0 -> 1), ``periods`` full periods, one fade-out
  period. The full periods are a periodic steady state: an FFT over a whole number
  of them has no leakage (core/identification.py analyses them).

Multisine: ``lines_per_axis`` lines per axis on the odd harmonics k / period_s
between the ends of ``band_hz`` (an odd multisine: quadratic distortion falls on the
even lines), log-spaced, axis 1 and axis 2 on interleaved lines (each line
is excited on one axis only, so at every line the 2x2 plant sees one known input
direction from the excitation). Schroeder phases keep the crest factor low; line
amplitudes ``amplitude_rad / (1 + (f / corner_hz)^2)``: the loop's torque grows with
f^2 above the rigid mode, the roll-off keeps it inside the amplifier limit.
"""

from dataclasses import dataclass
import math

import numpy as np

from . import validation as check
from .plant import rest_state


@dataclass(frozen=True)
class ExcitationParams(check.ParameterGroup):
    """The identification run's poses and multisine; each field is a ROS parameter."""

    enabled: bool = check.param(False, 'hold the poses and excite the motor references '
                                '(the identification run) instead of following the path')
    pose_q1_rad: tuple = check.param((0.0, 0.3, -0.3), 'q1 of each held pose', 'rad')
    pose_q2_rad: tuple = check.param((0.6, 1.4, 2.2), 'q2 (elbow) of each held pose', 'rad')
    move_s: float = check.param(1.0, 'quintic joint move into each pose', 's', above=0.0)
    period_s: float = check.param(1.0, 'multisine period: the frequency resolution is its '
                                  'inverse', 's', above=0.0)
    periods: int = check.param(6, 'full periods analysed per pose (plus fade-in and '
                               'fade-out periods)', minimum=1)
    band_hz: tuple = check.param((1.0, 150.0), 'lowest and highest multisine line', 'Hz',
                                 above=0.0)
    lines_per_axis: int = check.param(24, 'multisine lines per axis', minimum=1)
    amplitude_rad: tuple = check.param((1.0e-4, 1.5e-4), 'motor reference amplitude per '
                                       'line below corner_hz, per axis', 'rad', minimum=0.0)
    corner_hz: float = check.param(20.0, 'line amplitudes fall as 1 / (1 + (f / corner)^2)',
                                   'Hz', above=0.0)

    def validate(self) -> 'ExcitationParams':
        """Raise ValueError naming the first field that breaks its rule."""
        if not isinstance(self.enabled, bool):
            raise ValueError(f'enabled must be true or false, got {self.enabled!r}')
        q1, q2 = tuple(self.pose_q1_rad), tuple(self.pose_q2_rad)
        if len(q1) < 1 or len(q1) != len(q2):
            raise ValueError('pose_q1_rad and pose_q2_rad must have the same number (>= 1) '
                             f'of entries, got {len(q1)} and {len(q2)}')
        for name, values in (('pose_q1_rad', q1), ('pose_q2_rad', q2)):
            for v in values:
                check.scalar(name, v)
        for q in q2:
            if abs(math.sin(q)) < 0.1:
                # at full stretch or folded the Jacobian is singular: no pose to hold
                raise ValueError(f'pose_q2_rad must keep |sin q2| >= 0.1, got {q!r}')
        for name in ('move_s', 'period_s', 'corner_hz'):
            check.scalar(name, getattr(self, name), positive=True)
        for name in ('periods', 'lines_per_axis'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be a positive integer, got {value!r}')
        lo, hi = check.pair('band_hz', self.band_hz, positive=True)
        if not lo < hi:
            raise ValueError(f'band_hz must be ascending, got {self.band_hz!r}')
        check.pair('amplitude_rad', self.amplitude_rad, nonnegative=True)
        available = len(_grid(lo, hi, self.period_s))
        if available < 2 * self.lines_per_axis:
            raise ValueError(f'lines_per_axis ({self.lines_per_axis}) needs '
                             f'{2 * self.lines_per_axis} odd harmonics of 1/period_s in '
                             f'band_hz, which holds {available}')
        return self


    @property
    def segment_s(self) -> float:
        """One pose: the move, the fade-in, the full periods and the fade-out."""
        return self.move_s + (self.periods + 2) * self.period_s

    @property
    def duration_s(self) -> float:
        return len(self.pose_q1_rad) * self.segment_s


def _grid(lo_hz: float, hi_hz: float, period_s: float) -> list:
    """
    Odd harmonic numbers k with k / period_s in [lo, hi] (a small tolerance for rounding).

    Odd only: a product of two odd harmonics is even, so the quadratic terms of eq. 2
    (Coriolis qd^2, D(q2) qdd) put their distortion on lines no axis excites.
    """
    first = max(1, math.ceil(lo_hz * period_s - 1e-9))
    last = math.floor(hi_hz * period_s + 1e-9)
    return [k for k in range(first, last + 1) if k % 2 == 1]


def line_harmonics(params: ExcitationParams) -> tuple:
    """
    Harmonic numbers (k of f = k / period_s) of the lines of axis 1 and of axis 2.

    2 L distinct harmonics log-spaced over the band (the lowest of the grid first), then
    dealt to the axes in turn: the two sets interleave and never share a line.
    """
    grid = np.array(_grid(params.band_hz[0], params.band_hz[1], params.period_s))
    count = 2 * params.lines_per_axis
    picks = []
    targets = np.geomspace(grid[0], grid[-1], count)
    for target in targets:
        # the nearest free harmonic: log spacing packs the low end, where the grid is coarse
        free = [k for k in grid if k not in picks]
        picks.append(min(free, key=lambda k: (abs(math.log(k / target)), k)))
    picks.sort()
    return tuple(picks[0::2]), tuple(picks[1::2])


class Excitation:
    """
    The identification reference of :class:`ExcitationParams` (module docstring).

    ``reference(t_s)`` gives the joint references (q_ref, qd_ref) held at the motor;
    the controller servoes the motors to them (no correction: the arm is free).
    """

    def __init__(self, params: ExcitationParams):
        self.params = params.validate()
        self.poses = tuple(zip(params.pose_q1_rad, params.pose_q2_rad))
        self.harmonics = line_harmonics(params)
        self._lines = []
        for axis in range(2):
            k = np.array(self.harmonics[axis], dtype=float)
            omega = 2.0 * math.pi * k / params.period_s
            amplitude = params.amplitude_rad[axis] / (1.0 + (k / params.period_s
                                                             / params.corner_hz) ** 2)
            count = len(k)
            # Schroeder phases: a flat-spectrum multisine with a low crest factor
            phase = -math.pi * np.arange(1, count + 1) * np.arange(count) / count
            self._lines.append((omega, amplitude, phase))

    @property
    def active(self) -> bool:
        return self.params.enabled

    @property
    def duration_s(self) -> float:
        return self.params.duration_s

    def initial_state(self) -> tuple:
        """Plant at rest, springs unloaded, at the first pose."""
        return rest_state(*self.poses[0])

    def analysed_windows(self) -> tuple:
        """Per pose: (pose (q1, q2), start of its full periods in s, number of periods)."""
        p = self.params
        return tuple((pose, i * p.segment_s + p.move_s + p.period_s, p.periods)
                     for i, pose in enumerate(self.poses))

    def multisine(self, axis: int, tau_s: float) -> tuple:
        """Excitation of ``axis`` (rad) and its rate (rad/s) at ``tau_s`` into its window."""
        omega, amplitude, phase = self._lines[axis]
        arg = omega * tau_s + phase
        return float(amplitude @ np.cos(arg)), float(-(amplitude * omega) @ np.sin(arg))

    def reference(self, t_s: float) -> tuple:
        """Joint references (q_ref, qd_ref) at ``t_s``: the held pose plus the multisine."""
        p = self.params
        index = min(max(int(t_s // p.segment_s), 0), len(self.poses) - 1)
        local = t_s - index * p.segment_s
        start = self.poses[max(index - 1, 0)]
        end = self.poses[index]
        if local < p.move_s:
            # the quintic smoothstep of the move: rest to rest, jerk-continuous
            tau = local / p.move_s
            s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
            sd = 30.0 * tau * tau * (1.0 - tau) ** 2 / p.move_s
            return (tuple(a + s * (b - a) for a, b in zip(start, end)),
                    tuple(sd * (b - a) for a, b in zip(start, end)))
        tau_s = local - p.move_s
        window_s = (p.periods + 2) * p.period_s
        if tau_s >= window_s:
            return end, (0.0, 0.0)
        # raised-cosine envelope over the first and last periods
        if tau_s < p.period_s:
            phase = math.pi * tau_s / p.period_s
            env, env_rate = 0.5 * (1.0 - math.cos(phase)), 0.5 * math.pi / p.period_s * \
                math.sin(phase)
        elif tau_s > window_s - p.period_s:
            phase = math.pi * (window_s - tau_s) / p.period_s
            env, env_rate = 0.5 * (1.0 - math.cos(phase)), -0.5 * math.pi / p.period_s * \
                math.sin(phase)
        else:
            env, env_rate = 1.0, 0.0
        q, qd = [], []
        for axis in range(2):
            value, rate = self.multisine(axis, tau_s)
            q.append(end[axis] + env * value)
            qd.append(env * rate + env_rate * value)
        return (q[0], q[1]), (qd[0], qd[1])
