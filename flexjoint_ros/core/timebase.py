"""
Integer-nanosecond sim time shared by the core loop and the node graph.

Both the in-process loop and the nodes derive every time in seconds from the
integer stamp through :func:`ns_to_s`, so that the two compute bit-identical
references and stamps.
"""

NS_PER_S = 1_000_000_000


def ns_to_s(stamp_ns: int) -> float:
    """Convert an integer nanosecond stamp to seconds (the one conversion used)."""
    return stamp_ns / NS_PER_S


def period_ns(control_period_s: float) -> int:
    """
    Return the control period as integer nanoseconds.

    Raises ValueError if ``control_period_s`` is not a positive whole number of ns.
    """
    if not control_period_s > 0.0:
        raise ValueError(f'control_period_s must be > 0, got {control_period_s!r}')
    dt_ns = round(control_period_s * NS_PER_S)
    if abs(dt_ns - control_period_s * NS_PER_S) > 1e-6 or dt_ns <= 0:
        raise ValueError(
            f'control_period_s must be a whole number of nanoseconds, got {control_period_s!r}')
    return dt_ns


def step_stamp_ns(step: int, dt_ns: int) -> int:
    """Return the stamp t_k of control step ``step``."""
    return step * dt_ns
