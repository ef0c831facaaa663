"""Milling force (eqs. 5-11): hand-computed steady value, engagement geometry, continuity."""

import math

import numpy as np
import pytest

from flexjoint_ros.core.milling import MillingModel, MillingParams, Workpiece

PARAMS = MillingParams()
WORKPIECE = Workpiece()
FEED_M_S = 0.06


def _quadrature_force(phi_s, phi_e, kr=0.3, feed=FEED_M_S):
    """Eq. 9 by brute-force quadrature (independent of the closed form in the module)."""
    phi = np.linspace(phi_s, phi_e, 200001)
    fz = feed / (4 * 18000 / 60)
    ft = 1.9e9 * 0.002 * fz * np.sin(phi)          # eqs. 5, 7
    fr = kr * ft                                     # eq. 6
    scale = 2.0 / math.pi                            # Z / (2 pi) with Z = 4
    f_feed = scale * np.trapezoid(ft * np.cos(phi) + fr * np.sin(phi), phi)
    f_normal = scale * np.trapezoid(-ft * np.sin(phi) + fr * np.cos(phi), phi)
    return f_feed, f_normal


def test_steady_force_matches_hand_computation():
    """Full 5 mm cut at 0.06 m/s, up milling: arc [0, 60 deg], F_y along the feed."""
    model = MillingModel(PARAMS, WORKPIECE)
    fx, fy = model.force(0.45, 0.0, 0.0, FEED_M_S)
    # by hand: Z/(2 pi) K_t a_p f_z = 120.96 N; P = 3/8, Q = pi/6 - sqrt(3)/8
    c = 2.0 / math.pi * 1.9e9 * 0.002 * 5e-5
    p, q = 3.0 / 8.0, math.pi / 6.0 - math.sqrt(3.0) / 8.0
    assert fy == pytest.approx(c * (p + 0.3 * q), rel=1e-12)
    assert fy == pytest.approx(56.50, abs=0.01)
    # e_n = +x for a ccw spindle and a +y feed
    assert fx == pytest.approx(c * (0.3 * p - q), rel=1e-12)
    f_feed, f_normal = _quadrature_force(0.0, math.pi / 3.0)
    assert (fy, fx) == pytest.approx((f_feed, f_normal), rel=1e-8)


def test_engaged_arc_is_the_cut_width():
    model = MillingModel(PARAMS, WORKPIECE)
    (lo, hi), = model.engaged_arcs(0.45, 0.0)
    assert lo == 0.0
    assert math.cos(hi) == pytest.approx(1.0 - 0.005 / 0.010)


def test_down_milling_reverses_the_arc():
    """A cw spindle on the same stock engages [120, 180] deg: thick chip first."""
    model = MillingModel(MillingParams(spindle_direction='cw'), WORKPIECE)
    (lo, hi), = model.engaged_arcs(0.45, 0.0)
    assert (lo, hi) == pytest.approx((2.0 * math.pi / 3.0, math.pi))
    fx, fy = model.force(0.45, 0.0, 0.0, FEED_M_S)
    f_feed, f_normal = _quadrature_force(2.0 * math.pi / 3.0, math.pi)
    # for cw, e_n = -x
    assert (fy, -fx) == pytest.approx((f_feed, f_normal), rel=1e-8)


def test_entry_and_exit_are_continuous_and_bracket_the_full_cut():
    """Sweep the tool along the line: zero, rising, full, falling, zero, without jumps."""
    model = MillingModel(PARAMS, WORKPIECE)
    y = np.linspace(-0.25, 0.25, 50001)        # 10 um steps
    f = np.array([model.force(0.45, yi, 0.0, FEED_M_S) for yi in y])
    mag = np.linalg.norm(f, axis=1)
    full = np.linalg.norm(model.force(0.45, 0.0, 0.0, FEED_M_S))
    touching = np.flatnonzero(mag > 0)
    first, last = y[touching[0]], y[touching[-1]]
    # first contact: the arc's far end (60 deg) reaches the corner y = -0.23
    assert first == pytest.approx(-0.23 - 0.01 * math.sin(math.pi / 3), abs=2e-5)
    assert last == pytest.approx(0.23, abs=2e-5)
    # continuity: the largest jump shrinks with the sampling step (a force with a
    # kink but no step: four times finer sampling, about four times smaller jumps)
    jump = np.max(np.abs(np.diff(f, axis=0)))
    fine_y = np.linspace(-0.25, 0.25, 200001)
    fine = np.array([model.force(0.45, yi, 0.0, FEED_M_S) for yi in fine_y])
    fine_jump = np.max(np.abs(np.diff(fine, axis=0)))
    assert jump < 0.005 * full
    assert fine_jump < 0.6 * jump
    assert mag.max() == pytest.approx(full, rel=1e-12)
    full_region = y[mag >= full * (1 - 1e-12)]
    assert full_region[0] == pytest.approx(-0.23, abs=2e-5)
    assert full_region[-1] == pytest.approx(0.23 - 0.01 * math.sin(math.pi / 3), abs=2e-5)


def test_partial_engagement_matches_quadrature_at_entry():
    """Half-way into the entry the arc is [asin((s0 - s_c)/R), 60 deg] (corner inside)."""
    model = MillingModel(PARAMS, WORKPIECE)
    y_c = -0.23 - 0.004
    (lo, hi), = model.engaged_arcs(0.45, y_c)
    assert lo == pytest.approx(math.asin(0.4))
    assert hi == pytest.approx(math.pi / 3.0)
    fx, fy = model.force(0.45, y_c, 0.0, FEED_M_S)
    assert (fy, fx) == pytest.approx(_quadrature_force(lo, hi), rel=1e-8)


def test_force_scales_with_feed_and_vanishes_without_it():
    model = MillingModel(PARAMS, WORKPIECE)
    f1 = np.array(model.force(0.45, 0.0, 0.0, FEED_M_S))
    f2 = np.array(model.force(0.45, 0.0, 0.0, 2 * FEED_M_S))
    assert f2 == pytest.approx(2 * f1)
    assert model.force(0.45, 0.0, 0.0, 0.0) == (0.0, 0.0)
    assert model.force(0.45, 0.0, 0.0, -FEED_M_S) == (0.0, 0.0)
    assert model.force(0.30, 0.0, 0.0, FEED_M_S) == (0.0, 0.0)


def test_rotated_geometry_gives_the_same_force_magnitudes():
    """The model is frame-independent: rotate the line and the stock by 30 degrees."""
    angle = math.radians(30.0)
    d = (math.cos(angle + math.pi / 2), math.sin(angle + math.pi / 2))
    rotated = Workpiece(line_origin_m=(0.1, 0.1), line_direction=d)
    model = MillingModel(PARAMS, rotated)
    centre = (0.1 + 0.26 * d[0], 0.1 + 0.26 * d[1])
    fx, fy = model.force(*centre, FEED_M_S * d[0], FEED_M_S * d[1])
    f_feed = fx * d[0] + fy * d[1]
    assert f_feed == pytest.approx(56.50, abs=0.01)
    assert math.hypot(fx, fy) == pytest.approx(
        np.linalg.norm(MillingModel(PARAMS, WORKPIECE).force(0.45, 0.0, 0.0, FEED_M_S)))


@pytest.mark.parametrize('field, value', [
    ('tool_radius_m', 0.0), ('teeth', 0), ('teeth', 2.5), ('spindle_direction', 'up'),
    ('radial_force_ratio', -0.1), ('specific_cutting_force_n_per_m2', 'big')])
def test_bad_milling_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        MillingParams(**{field: value}).validate()


@pytest.mark.parametrize('field, value', [
    ('line_direction', (1.0, 1.0)), ('stock_end_m', 0.0), ('material_side', 'up')])
def test_bad_workpiece_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Workpiece(**{field: value}).validate()
