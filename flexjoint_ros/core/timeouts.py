"""
Steady-clock timeouts of the lockstep's time source (plant_simulator): their rules.

One table of bounds serves the node's descriptor ranges, its start-up check
and its runtime updates, so the three cannot disagree.
"""

from dataclasses import dataclass, fields

from . import validation as check

# name: (minimum, maximum), s. Every one must be finite and positive. The minima keep
# the watchdog (every 20 ms) meaningful: a resend publishes the step again through the
# same writers, so resending faster than a loaded graph replies only queues repeats
# behind the step it waits for; a reply or start timeout below 0.1 s fails a healthy
# graph on a busy machine. The maxima: an hour of steady-clock wait is beyond any run;
# resending more seldom than once a minute is no protection against a lost message.
BOUNDS = {
    'reply_timeout_s': (0.1, 3600.0),
    'start_timeout_s': (0.1, 3600.0),
    'resend_after_s': (0.1, 60.0),
    'linger_s': (0.1, 3600.0),
}


def check_timeout(name: str, value) -> float:
    """Return ``value`` as seconds within the bounds of ``name``, or raise ValueError naming it."""
    minimum, maximum = BOUNDS[name]
    return check.scalar(name, value, minimum=minimum, maximum=maximum)


@dataclass(frozen=True)
class PlantTimeouts(check.ParameterGroup):
    """The plant's steady-clock waits, s (docs/interfaces.md, Time and lockstep)."""

    reply_timeout_s: float = check.param(
        10.0, 'steady-clock wait for a step reply before failing (tunable)', 's',
        *BOUNDS['reply_timeout_s'])
    start_timeout_s: float = check.param(
        30.0, 'steady-clock wait for discovery before failing (tunable)', 's',
        *BOUNDS['start_timeout_s'])
    resend_after_s: float = check.param(
        0.5, 'steady-clock wait before the current step is published again: every node '
        'answers a repeated stamp from its cache, so a message or executor event lost under '
        'load cannot stall the lockstep (tunable)', 's', *BOUNDS['resend_after_s'])
    linger_s: float = check.param(
        30.0, 'after the last step, longest steady-clock wait for every reader to acknowledge '
        "all of the plant's samples before the node exits (tunable)", 's', *BOUNDS['linger_s'])

    def validate(self) -> 'PlantTimeouts':
        for f in fields(self):
            check_timeout(f.name, getattr(self, f.name))
        return self
