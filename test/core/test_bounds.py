"""The integration limit of the estimators and the derived error bounds (core/bounds.py)."""

from dataclasses import replace
import math

import numpy as np
import pytest

from flexjoint_ros.core import bounds
from flexjoint_ros.core.observer import HighGainObserver, ObserverParams
from flexjoint_ros.core.robot import inverse_kinematics, RobotModel, RobotParams

MODEL = RobotModel(RobotParams())
DT_S = 1e-4


def _rk4_map(a: float, G: float, substeps: int) -> np.ndarray:
    """RK4's one-period map of one axis's linear error chain A - Gamma_G L C, scaled."""
    p = G * a
    # the chain in coordinates scaled by p^i (z1, q / p, qd / p^2, w / p^3): entries of
    # order one (unscaled they span 1 .. p^4 dt, and the 4-fold root is lost in rounding)
    m = np.array([[-4.0, 1.0, 0.0, 0.0], [-6.0, 0.0, 1.0, 0.0], [-4.0, 0.0, 0.0, 1.0],
                  [-1.0, 0.0, 0.0, 0.0]]) * p
    hm = m * DT_S / substeps
    step = np.eye(4) + hm + hm @ hm / 2.0 + hm @ hm @ hm / 6.0 + hm @ hm @ hm @ hm / 24.0
    return np.linalg.matrix_power(step, substeps)


def _rk4_map_spectral_radius(a: float, G: float, substeps: int) -> float:
    return float(np.abs(np.linalg.eigvals(_rk4_map(a, G, substeps))).max())


@pytest.mark.parametrize('G, substeps', [(1.0, 1), (1.5, 1), (1.0, 3)])
def test_the_gain_limit_is_the_edge_of_rk4_stability(G, substeps):
    """Just below the limit RK4's map of the linear part contracts, just above it grows."""
    limit = bounds.hgo_gain_limit(G, substeps, DT_S)
    assert _rk4_map_spectral_radius(0.99 * limit, G, substeps) < 1.0
    assert _rk4_map_spectral_radius(1.01 * limit, G, substeps) > 1.0
    below = ObserverParams(a=0.99 * limit, G=G, substeps=substeps)
    bounds.check_integrable(below, MODEL, DT_S)               # passes
    with pytest.raises(ValueError, match=rf'a <= {limit:.6g}'):
        bounds.check_integrable(replace(below, a=1.01 * limit), MODEL, DT_S)
    # the real root of R(x) = 1 (RK4's stability polynomial)
    assert bounds.rk4_amplification(bounds.RK4_REAL_LIMIT) == pytest.approx(1.0, abs=1e-12)


def _production_map(a: float) -> np.ndarray:
    """Return the production observer's one-period map at rest, axis 1, scaled as _rk4_map."""
    q = inverse_kinematics(MODEL, 0.45, 0.0, 1)
    observer = HighGainObserver(ObserverParams(a=a), MODEL)
    observer.reset(q, (0.0, 0.0))
    z0 = np.array(observer.z)
    scale = np.repeat([1.0, a, a * a, a ** 3], 2)
    jac = np.empty((8, 8))
    for i in range(8):
        ends = []
        for sign in (1.0, -1.0):
            observer.z = tuple(z0 + sign * 1e-6 * scale[i] * np.eye(8)[i])
            observer._previous = (tuple(q), (0.0, 0.0))
            ends.append(np.array(observer.step(q, (0.0, 0.0), (0.0, 0.0), DT_S)))
        jac[:, i] = (ends[0] - ends[1]) / (2e-6 * scale)
    axis1 = [0, 2, 4, 6]
    return jac[np.ix_(axis1, axis1)]


@pytest.mark.parametrize('fraction', [0.9, 1.1])
def test_the_production_observer_step_is_the_rk4_map_the_limit_assumes(fraction):
    """Its own step (psi, saturations, interpolation) linearised: RK4 of A - Gamma L C."""
    a = fraction * bounds.hgo_gain_limit(1.0, 1, DT_S)
    expected = _rk4_map(a, 1.0, 1)
    assert np.abs(_production_map(a) - expected).max() < 1e-3 * np.abs(expected).max()
    assert (_rk4_map_spectral_radius(a, 1.0, 1) < 1.0) == (fraction < 1.0)


def test_a_kalman_prediction_of_a_stiffer_robot_needs_substeps():
    """The equivalent check: the plant's eigenvalues inside RK4's region at h = dt/substeps."""
    kalman = ObserverParams(method='kalman')
    bounds.check_integrable(kalman, MODEL, DT_S)
    robot = RobotParams()
    stiff = RobotModel(replace(robot, joint_stiffness_nm_per_rad=tuple(
        1e4 * k for k in robot.joint_stiffness_nm_per_rad)))
    with pytest.raises(ValueError, match='kalman prediction.*raise substeps to at least'):
        bounds.check_integrable(kalman, stiff, DT_S)
    lam = np.abs(bounds._plant_eigenvalues(stiff)).max()
    enough = math.ceil(lam * DT_S / 2.0)           # |h lambda| <= 2 inside the region
    bounds.check_integrable(replace(kalman, substeps=enough), stiff, DT_S)


@pytest.mark.parametrize('a, G', [(2000.0, 1.0), (800.0, 2.0)])
def test_the_error_gains_of_the_force_rate_are_the_derived_closed_forms(a, G):
    """From w' to (e_q, e_qd, e_w): 4 / p^3, 6 / p^2, 4 / p, p = G a (observer_derivation)."""
    p = G * a
    gains = bounds.error_gains(a, G)
    assert gains['d'] == pytest.approx((4.0 / p ** 3, 6.0 / p ** 2, 4.0 / p), rel=1e-4)
    # a constant position error n moves the q estimate by n (DC gain 1) and more at peaks
    assert gains['n'][0] >= 1.0


def test_the_substeps_cap_is_where_rk4_error_reaches_rounding():
    """At the cap's step RK4's error of the fastest mode is rounding; at twice it, not."""
    def rk4_error(z):
        # e^z - R(z): the Taylor terms RK4 leaves out, summed without cancellation
        return abs(math.fsum(z ** n / math.factorial(n) for n in range(5, 25)))

    z = -bounds.RK4_ROUNDOFF_STEP
    assert rk4_error(z) <= 2.0 ** -52 < rk4_error(2 * z)
    params = ObserverParams()
    cap, fastest = bounds.substeps_limit(params, MODEL, DT_S)
    assert fastest == params.G * params.a            # the hgo's poles are its fastest mode
    assert cap == math.ceil(fastest * DT_S / bounds.RK4_ROUNDOFF_STEP)
    bounds.check_integrable(replace(params, substeps=cap), MODEL, DT_S)
    with pytest.raises(ValueError, match=f'substeps = {cap + 1}: .* substeps <= {cap}'):
        bounds.check_integrable(replace(params, substeps=cap + 1), MODEL, DT_S)


def test_an_unstable_loop_is_told_by_two_linearisations():
    """Damping ratio 0.05: the analytic one-step map and finite differences agree, > 1."""
    from flexjoint_ros.core import linearization as lin
    from flexjoint_ros.core.scenario import Scenario

    stable = Scenario()
    bounds.check_loop_stable(stable)
    weak = replace(stable, controller=replace(stable.controller,
                                              velocity_damping_ratio=(0.05, 0.05)))
    with pytest.raises(ValueError, match='spectral radius of 1.01106 > 1'):
        bounds.check_loop_stable(weak)
    numerical = lin.spectral_radius(lin.numerical_loop_matrix(lin.operating_loop(weak, 1)))
    assert numerical == pytest.approx(bounds.loop_radius(weak), abs=1e-6)
