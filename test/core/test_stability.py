"""
Every estimator with every correction (issue 19): the frozen-time loop, derived and measured.

Independent checks: the one-step map derived from the Kalman filters' own Jacobians and
gain against finite differences of the production loop; the frozen-time eigenvalues of
the loop with each estimator's force fed forward; the refusal of a combination that
cannot help.
"""

from dataclasses import replace

import numpy as np
import pytest

from flexjoint_ros.core import linearization as lin
from flexjoint_ros.core.correction import CorrectionParams
from flexjoint_ros.core.scenario import load_scenario

SCENARIO = load_scenario()
ENCODER_ALONE = replace(SCENARIO, encoder_case='quantized_fd_speed')
# first contact at 0.5307 s, full engagement 0.675 s: entry, engagement, cut
ENTRY, ENGAGING, STEADY = 5400, 6200, 12000


def combination(scenario, method: str, mode: str = 'estimated', **correction):
    return replace(scenario, observer=replace(scenario.observer, method=method),
                   correction=replace(scenario.correction, mode=mode, **correction))


@pytest.mark.parametrize('method, base', [('kalman', SCENARIO), ('kalman', ENCODER_ALONE),
                                          ('ekf', ENCODER_ALONE)],
                         ids=['kalman-speed', 'kalman-encoder_alone', 'ekf-encoder_alone'])
def test_the_derived_map_of_the_kalman_loop_is_the_production_loops(method, base):
    """x_hat_k = (I - L C)(A x_hat + B gamma) + L y, composed, equals finite differences."""
    loop = lin.operating_loop(combination(base, method), ENGAGING)
    analytic = lin.analytic_loop_matrix(loop)
    cols = lin.derived_columns(loop)
    numerical = lin.numerical_loop_matrix(loop)[np.ix_(cols, cols)]
    assert np.abs(analytic - numerical).max() <= 1e-7 * np.abs(numerical).max()
    # the eigenvalues near z = 1 come in close pairs (sensitive to 1e-7 of the entries
    # as its square root); the spectral radius and the least damped mode are not
    ma, mn = (lin.least_damped_mode(m, loop.dt_s) for m in (analytic, numerical))
    assert abs(ma['radius'] - mn['radius']) < 1e-6      # 0.01 1/s of decay rate
    assert abs(ma['zeta'] - mn['zeta']) < 1e-3
    assert abs(ma['omega_rad_s'] / mn['omega_rad_s'] - 1.0) < 1e-3


def test_the_kalman_force_fed_forward_at_the_hgo_bandwidth_runs_away_in_the_cut():
    """
    Issue 19, finding 1: at 200 rad/s the loop through the cut is unstable with kalman.

    The cut's force grows with the tool's position; fed forward through the Kalman
    filter's estimate, whose error modes ring near the joint modes (zeta 0.16-0.24 at
    170-300 rad/s), the loop grows at about 200 rad/s. Without that process stiffness
    (the same matrix, dF/dx = 0) it is stable: the mechanism is the loop through the cut.
    """
    scenario = combination(ENCODER_ALONE, 'kalman', kalman_force_filter_rad_s=200.0)
    loop = lin.operating_loop(scenario, STEADY)
    modes = lin.loop_modes(loop)
    assert modes['radius'] > 1.0 and 150.0 < modes['omega_rad_s'] < 250.0
    stiff = lin.force_sensitivity
    try:
        lin.force_sensitivity = lambda *args, **kw: (np.zeros((2, 2)), np.zeros((2, 2)))
        assert lin.spectral_radius(lin.analytic_loop_matrix(loop)) < 1.0
    finally:
        lin.force_sensitivity = stiff


def test_kalman_with_the_correction_is_stable_at_entry_engagement_and_in_the_cut():
    """The default: the Kalman filters' estimate through 35 rad/s; every |z| < 1."""
    modes = lin.combination_modes(combination(ENCODER_ALONE, 'kalman'),
                                  {'entry': ENTRY, 'engaging': ENGAGING, 'steady': STEADY})
    for point, mode in modes.items():
        assert mode['radius'] < 1.0 and mode['zeta'] > 0.0, (point, mode)


def test_least_damped_mode_reads_a_known_oscillator():
    """A discretised 2nd-order mode of zeta 0.1 at 150 rad/s and a decaying real mode."""
    dt = 1e-4
    w, zeta = 150.0, 0.1
    lam = -zeta * w + 1j * w * np.sqrt(1 - zeta ** 2)
    z = np.exp(lam * dt)
    matrix = np.array([[z.real, -z.imag, 0.0], [z.imag, z.real, 0.0], [0.0, 0.0, 0.5]])
    mode = lin.least_damped_mode(matrix, dt)
    assert mode['zeta'] == pytest.approx(zeta, rel=1e-9)
    assert mode['omega_rad_s'] == pytest.approx(w, rel=1e-9)
    assert mode['radius'] == pytest.approx(abs(z), rel=1e-12)
    # an unstable mode reads zeta < 0
    assert lin.least_damped_mode(np.diag([1.001, 0.5]), dt)['zeta'] < 0.0


def test_the_hgo_on_the_encoder_alone_is_refused_with_the_correction():
    """Issue 19, finding 3: one line that says why, at start; the rest still run."""
    with pytest.raises(ValueError, match='hgo on the encoder alone.*worse than none'):
        combination(ENCODER_ALONE, 'hgo').validate()
    with pytest.raises(ValueError, match='speed_source finite_difference'):
        CorrectionParams(mode='estimated', speed_source='finite_difference').validate()
    for ok in (combination(ENCODER_ALONE, 'hgo', 'truth'), combination(ENCODER_ALONE, 'kalman'),
               combination(SCENARIO, 'hgo')):
        ok.validate()


def test_the_loop_takes_its_filter_from_the_estimator_behind_the_estimate():
    """Kalman filters: kalman_force_filter_rad_s; hgo and truth: force_filter_rad_s."""
    assert combination(SCENARIO, 'kalman').loop_correction.filter_rad_s == 35.0
    assert combination(SCENARIO, 'ekf').loop_correction.filter_rad_s == 35.0
    assert combination(SCENARIO, 'hgo').loop_correction.filter_rad_s == 200.0
    assert combination(SCENARIO, 'kalman', 'truth').loop_correction.filter_rad_s == 200.0


def test_a_prescribed_decay_puts_every_error_pole_of_the_kalman_design_inside_it():
    """kalman_min_decay_1_s sigma: |eig((I - L C) A)| < exp(-sigma dt); 0 is the plain DARE."""
    from flexjoint_ros.core.kalman import KalmanObserver
    from flexjoint_ros.core.robot import RobotModel
    dt = 1e-4
    radii = {}
    for sigma in (0.0, 100.0):
        filt = KalmanObserver(replace(SCENARIO.observer, method='kalman',
                                      kalman_min_decay_1_s=sigma), RobotModel(SCENARIO.robot))
        filt.reset((0.3, 1.2), (0.0, 0.0))
        filt.design(dt)
        radii[sigma] = np.abs(np.linalg.eigvals(filt.error_matrix())).max()
    assert radii[0.0] > np.exp(-100.0 * dt)          # the plain design is slower than that
    assert radii[100.0] < np.exp(-100.0 * dt)


def test_the_weld_plunge_with_the_kalman_estimate_fed_forward_is_stable_at_its_bandwidth():
    """
    Issue 19, finding 2: at 200 rad/s the weld's plunge grows (the limit cycle seen).

    The traverse force rises steeply with the tool's forward speed (about 1e5 N s/m near
    rest); the correction feeding it forward through the Kalman estimate makes a mode at
    about 20 rad/s grow. Through the Kalman filters' own bandwidth it decays.
    """
    weld = load_scenario('config/scenario_fsw.yaml')
    plunge = {'plunge': 4000}
    fast = lin.combination_modes(combination(weld, 'kalman', kalman_force_filter_rad_s=200.0),
                                 plunge)['plunge']
    assert fast['radius'] > 1.0 and fast['omega_rad_s'] < 50.0
    assert lin.combination_modes(combination(weld, 'kalman'), plunge)['plunge']['radius'] < 1.0
