"""
Motor encoder: 12-bit quantization of the rotor angle and the motor speed.

The encoder counts the rotor angle theta = N q_m in quanta h = 2 pi / 4096
(the paper's h), so the gear-output quantum is h / N. Rounding to the nearest
count (a mid-tread quantizer, error within h/2) is used rather than truncation,
which would bias every measurement by -h/2. The speed is either measured by a
separate sensor (``exact``, what the paper's results imply) or derived from the
quantized position by a backward difference (``finite_difference``).
"""

import math

from . import validation as check

SPEED_SOURCES = ('exact', 'finite_difference')
DEFAULT_COUNTS_PER_REV = 4096


def quantize(theta_rad: float, quantum_rad: float) -> float:
    """Round ``theta_rad`` to the nearest multiple of ``quantum_rad``."""
    return quantum_rad * round(theta_rad / quantum_rad)


class EncoderQuantizer:
    """
    Both axes' encoders; state is the previous quantized position (for FD speed).

    ``quantize_position`` False passes positions through (the paper's exact case).
    """

    def __init__(self, gear_ratios, counts_per_rev: int = DEFAULT_COUNTS_PER_REV,
                 speed_source: str = 'exact', quantize_position: bool = True):
        self.gear_ratios = check.pair('gear_ratios', gear_ratios, positive=True)
        if not isinstance(counts_per_rev, int) or isinstance(counts_per_rev, bool) \
                or counts_per_rev < 1:
            raise ValueError(f'counts_per_rev must be a positive integer, got {counts_per_rev!r}')
        self.counts_per_rev = int(counts_per_rev)
        self.speed_source = check.choice('speed_source', speed_source, SPEED_SOURCES)
        self.quantize_position = bool(quantize_position)
        self.rotor_quantum_rad = 2.0 * math.pi / self.counts_per_rev
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample (the next FD speed is taken as zero)."""
        self._previous = None

    def link_quantum_rad(self, axis: int) -> float:
        """Gear-output quantum h / N of ``axis``."""
        return self.rotor_quantum_rad / self.gear_ratios[axis]

    def measure_position(self, q_m: tuple) -> tuple:
        """Quantized gear-output positions q_m (rad) as the drive sees them."""
        if not self.quantize_position:
            return (float(q_m[0]), float(q_m[1]))
        h = self.rotor_quantum_rad
        n1, n2 = self.gear_ratios
        return (quantize(n1 * q_m[0], h) / n1, quantize(n2 * q_m[1], h) / n2)

    def step(self, q_m: tuple, qd_m: tuple, dt_s: float) -> tuple:
        """
        Measure one sample: return ((q_m1, q_m2), (qd_m1, qd_m2)) as the drive sees them.

        ``dt_s`` is the sample period used by the finite-difference speed.
        """
        position = self.measure_position(q_m)
        if self.speed_source == 'exact':
            speed = (float(qd_m[0]), float(qd_m[1]))
        else:
            if self._previous is None:
                speed = (0.0, 0.0)
            else:
                speed = ((position[0] - self._previous[0]) / dt_s,
                         (position[1] - self._previous[1]) / dt_s)
        self._previous = position
        return position, speed
