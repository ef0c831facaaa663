"""Encoder quantizer of core.encoder: quantum grid, error bound, monotonicity and speeds."""

import math

import numpy as np
import pytest

from flexjoint_ros.core.encoder import EncoderQuantizer

GEARS = (157.0, 80.0)
H = 2 * math.pi / 4096
DT = 1e-4


def _link_quanta(counts_per_rev, gears=GEARS):
    return [2 * math.pi / counts_per_rev / n for n in gears]


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.mark.parametrize('counts_per_rev', [4096, 1000, 1])
def test_link_quantum_is_rotor_quantum_over_gear(counts_per_rev):
    enc = EncoderQuantizer(GEARS, counts_per_rev=counts_per_rev)
    for axis, quantum in enumerate(_link_quanta(counts_per_rev)):
        assert enc.link_quantum_rad(axis) == pytest.approx(quantum, rel=1e-15)


@pytest.mark.parametrize('counts_per_rev', [4096, 1000])
def test_output_is_integer_multiple_of_link_quantum(rng, counts_per_rev):
    enc = EncoderQuantizer(GEARS, counts_per_rev=counts_per_rev)
    quanta = _link_quanta(counts_per_rev)
    for q in rng.uniform(-3.0, 3.0, (2000, 2)):
        out = enc.measure_position(tuple(q))
        for axis in range(2):
            k = out[axis] / quanta[axis]
            assert abs(k - round(k)) < 1e-9


@pytest.mark.parametrize('counts_per_rev', [4096, 1000])
def test_error_within_half_link_quantum(rng, counts_per_rev):
    enc = EncoderQuantizer(GEARS, counts_per_rev=counts_per_rev)
    quanta = np.array(_link_quanta(counts_per_rev))
    # Random angles plus angles just either side of the half-quantum decision points.
    k = rng.integers(-20000, 20000, (500, 1))
    near_edges = (k + 0.5) * quanta + np.array([[-1e-14], [1e-14]]).repeat(250, axis=0)
    samples = np.vstack([rng.uniform(-3.0, 3.0, (2000, 2)), near_edges])
    for q in samples:
        err = np.array(enc.measure_position(tuple(q))) - q
        assert np.all(np.abs(err) <= quanta / 2 + 1e-15)


def test_error_is_zero_on_the_quantum_grid():
    enc = EncoderQuantizer(GEARS)
    for k in range(-5000, 5001, 7):
        q = tuple(H * k / n for n in GEARS)
        assert enc.measure_position(q) == q


def test_quantized_position_reaches_a_full_quantum_error_only_at_half_steps():
    """Rounding (mid-tread), not truncation: +-0.4 quantum rounds back to the grid point."""
    enc = EncoderQuantizer(GEARS)
    quanta = _link_quanta(4096)
    base = tuple(H * 10 / n for n in GEARS)
    for fraction in (0.4, -0.4):
        q = tuple(b + fraction * h for b, h in zip(base, quanta))
        out = enc.measure_position(q)
        assert out == pytest.approx(base, abs=1e-18)


@pytest.mark.parametrize('axis', [0, 1])
def test_monotone_non_decreasing_over_dense_sweep(axis):
    enc = EncoderQuantizer(GEARS)
    sweep = np.linspace(-0.01, 0.01, 100001)
    out = np.array([enc.measure_position((v, v))[axis] for v in sweep])
    assert np.all(np.diff(out) >= 0.0)
    # The sweep crosses many quanta, so the staircase really steps.
    steps = np.count_nonzero(np.diff(out))
    assert steps == pytest.approx(0.02 / enc.link_quantum_rad(axis), abs=2)


def test_unquantized_position_passes_through_exactly(rng):
    enc = EncoderQuantizer(GEARS, quantize_position=False)
    for q in rng.uniform(-3.0, 3.0, (200, 2)):
        q = tuple(q)
        assert enc.measure_position(q) == q
        position, _ = enc.step(q, (0.0, 0.0), DT)
        assert position == q


@pytest.mark.parametrize('quantize', [True, False])
def test_exact_speed_passes_through(rng, quantize):
    enc = EncoderQuantizer(GEARS, speed_source='exact', quantize_position=quantize)
    for q, qd in zip(rng.uniform(-3, 3, (100, 2)), rng.uniform(-5, 5, (100, 2))):
        _, speed = enc.step(tuple(q), tuple(qd), DT)
        assert speed == tuple(qd)


def _reference_quantize(q, counts_per_rev=4096, gears=GEARS):
    h = 2 * math.pi / counts_per_rev
    n = np.array(gears)
    return h * np.round(n * np.asarray(q) / h) / n


@pytest.mark.parametrize('quantize', [True, False])
def test_finite_difference_speed(quantize):
    enc = EncoderQuantizer(GEARS, speed_source='finite_difference', quantize_position=quantize)
    t = DT * np.arange(400)
    q_m = np.stack([0.3 + 0.2 * np.sin(20 * t), -0.5 + 0.1 * t ** 2], axis=1)
    true_speed = np.stack([4.0 * np.cos(20 * t), 0.2 * t], axis=1)
    measured = q_m if not quantize else _reference_quantize(q_m)
    speeds = []
    for k in range(len(t)):
        position, speed = enc.step(tuple(q_m[k]), tuple(true_speed[k]), DT)
        np.testing.assert_allclose(position, measured[k], rtol=0, atol=1e-15)
        speeds.append(speed)
    speeds = np.array(speeds)
    assert tuple(speeds[0]) == (0.0, 0.0)
    expected = np.diff(measured, axis=0) / DT
    np.testing.assert_allclose(speeds[1:], expected, rtol=0, atol=1e-9)
    # And it is not the true speed passed through.
    assert np.abs(speeds[1:] - true_speed[1:]).max() > 1e-3


def test_reset_forgets_previous_sample():
    enc = EncoderQuantizer(GEARS, speed_source='finite_difference')
    enc.step((0.0, 0.0), (0.0, 0.0), DT)
    _, speed = enc.step((0.01, -0.02), (0.0, 0.0), DT)
    assert speed[0] > 0.0 and speed[1] < 0.0
    enc.reset()
    _, speed = enc.step((0.5, 0.5), (0.0, 0.0), DT)
    assert speed == (0.0, 0.0)
    position, speed = enc.step((0.5 + 1e-3, 0.5), (0.0, 0.0), DT)
    first = _reference_quantize((0.5, 0.5))
    np.testing.assert_allclose(speed, (np.array(position) - first) / DT, atol=1e-9)


@pytest.mark.parametrize('kwargs, name', [
    ({'speed_source': 'kalman'}, 'speed_source'),
    ({'speed_source': ''}, 'speed_source'),
    ({'counts_per_rev': 0}, 'counts_per_rev'),
    ({'counts_per_rev': -4096}, 'counts_per_rev'),
    ({'counts_per_rev': 4096.5}, 'counts_per_rev'),
    ({'counts_per_rev': True}, 'counts_per_rev'),
    ({'gear_ratios': (-157.0, 80.0)}, 'gear_ratios'),
    ({'gear_ratios': (157.0, 0.0)}, 'gear_ratios'),
    ({'gear_ratios': (157.0, 80.0, 1.0)}, 'gear_ratios'),
])
def test_bad_arguments_raise_naming_them(kwargs, name):
    args = {'gear_ratios': GEARS, **kwargs}
    with pytest.raises(ValueError, match=name):
        EncoderQuantizer(**args)
