"""Integer-nanosecond sim time of core.timebase: conversions, period checks and stamps."""

import pytest

from flexjoint_ros.core.timebase import NS_PER_S, ns_to_s, period_ns, step_stamp_ns


@pytest.mark.parametrize('stamp_ns, seconds', [
    (0, 0.0),
    (1, 1e-9),
    (100_000, 1e-4),
    (1_500_000_000, 1.5),
    (-2_000_000_000, -2.0),
    (3_600 * NS_PER_S, 3600.0),
])
def test_ns_to_s(stamp_ns, seconds):
    assert ns_to_s(stamp_ns) == seconds


@pytest.mark.parametrize('period_s, expected', [
    (1e-4, 100_000),
    (1e-3, 1_000_000),
    (2.5e-4, 250_000),
    (0.5, 500_000_000),
    (1e-9, 1),
    (1, NS_PER_S),
    (2.0, 2 * NS_PER_S),
])
def test_period_ns(period_s, expected):
    result = period_ns(period_s)
    assert result == expected
    assert isinstance(result, int)


@pytest.mark.parametrize('period_s', [0.0, 0, -1e-4, -1.0, 1.5e-10, 1.5e-9, 1e-4 + 3e-13,
                                      float('nan')])
def test_period_ns_rejects_non_positive_or_fractional_ns(period_s):
    with pytest.raises(ValueError, match='control_period_s'):
        period_ns(period_s)


@pytest.mark.parametrize('step, dt_ns, expected', [
    (0, 100_000, 0),
    (1, 100_000, 100_000),
    (3, 100_000, 300_000),
    (10_000_000, 100_000, 1_000_000_000_000),
])
def test_step_stamp_ns(step, dt_ns, expected):
    result = step_stamp_ns(step, dt_ns)
    assert result == expected
    assert isinstance(result, int)


def test_stamps_do_not_accumulate_float_error():
    """t_k from the integer stamp is the correctly rounded k * 1e-4, unlike a running sum."""
    dt_ns = period_ns(1e-4)
    running = 0.0
    for k in range(1, 200_001):
        running += 1e-4
        assert ns_to_s(step_stamp_ns(k, dt_ns)) == k / 10_000
    assert ns_to_s(step_stamp_ns(200_000, dt_ns)) == 20.0
    assert running != 20.0


def test_history_times_are_the_correctly_rounded_seconds_of_the_stamps():
    # History.t_s goes through ns_to_s, as the nodes do: stamp_ns * 1e-9 is off by one
    # ulp on about 40 % of a run's stamps (1e-9 is not exact in binary)
    from fractions import Fraction

    import numpy as np

    from flexjoint_ros.core.simulation import History

    stamps = np.arange(0, 20_001, dtype=np.int64) * 100_000
    empty = np.zeros((len(stamps), 2))
    history = History(stamps, np.zeros((len(stamps), 8)), *[empty] * 9)
    exact = [float(Fraction(int(ns), NS_PER_S)) for ns in stamps]
    assert history.t_s.tolist() == exact
    assert (stamps * 1e-9).tolist() != exact
