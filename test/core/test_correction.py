"""
The observer-based tool-path correction: stability, what it leaves, bumpless switching.

Independent checks: the derived linearisation against finite differences of the
production loop; the frozen-time eigenvalues along the path (entry, cut, exit);
what the joint compliance predicts is left when a term is not compensated; the
estimate against the truth bound; the torque across a runtime switch.
"""

import copy
from dataclasses import replace

import numpy as np
import pytest

from flexjoint_ros.core import linearization as lin
from flexjoint_ros.core.correction import CorrectionParams, link_deflection
from flexjoint_ros.core.metrics import tool_errors
from flexjoint_ros.core.robot import jacobian_array, RobotModel
from flexjoint_ros.core.simulation import ClosedLoop, simulate
from flexjoint_ros.core.trajectory import joint_reference_with_acceleration
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

SCENARIO = load_scenario()
EXACT = replace(SCENARIO, encoder_case='exact')
# first contact at 0.5307 s, full engagement 0.675 s, exit from 8.197 s, last contact 8.342 s
POINTS = {'entry': 5400, 'engaging': 6200, 'steady': 20000, 'exit': 82800}


def with_mode(scenario, mode: str, **changes):
    return replace(scenario, correction=replace(scenario.correction, mode=mode, **changes))


# The tests on `loops` and `short_runs` are marked slow (out of make test-fast, still in make
# test): the two fixtures step 248,000 and 105,000 loop steps, 17 s and 9 s of CPU.
SLOW = pytest.mark.slow


@pytest.fixture(scope='module')
def loops():
    """Return the exact-measurement loop of each mode, stopped at each point of the path."""
    out = {}
    for mode in ('none', 'truth', 'estimated'):
        loop = ClosedLoop(with_mode(EXACT, mode))
        for name, k in POINTS.items():
            while loop.k < k:
                loop.step()
            out[mode, name] = copy.deepcopy(loop)
    return out


@SLOW
@pytest.mark.parametrize('mode', ['none', 'truth'])
@pytest.mark.parametrize('point', list(POINTS))
def test_the_derived_linearisation_is_the_production_loops(loops, mode, point):
    """The hand-derived one-step map equals finite differences of the code, to 1e-6."""
    loop = loops[mode, point]
    analytic = lin.analytic_loop_matrix(loop)
    cols = lin.derived_columns(loop)
    numerical = lin.numerical_loop_matrix(loop)[np.ix_(cols, cols)]
    scale = np.abs(numerical).max()
    assert np.abs(analytic - numerical).max() <= 1e-6 * scale
    # and so are the eigenvalues, the slowest modes included
    za = np.sort_complex(np.linalg.eigvals(analytic))
    zn = np.sort_complex(np.linalg.eigvals(numerical))
    assert np.abs(za - zn).max() < 1e-6


@SLOW
@pytest.mark.parametrize('mode', ['none', 'truth', 'estimated'])
def test_the_loop_is_stable_at_every_point_of_the_path(loops, mode):
    """Every frozen-time eigenvalue inside the unit circle: at entry, in the cut, at exit."""
    for point in POINTS:
        matrix = lin.numerical_loop_matrix(loops[mode, point])
        z = np.linalg.eigvals(matrix)
        if mode == 'none':
            # the correction's filter is not in the paper's loop: it holds (eigenvalue 1)
            z = np.linalg.eigvals(np.delete(np.delete(matrix, [12, 13], 0), [12, 13], 1))
        assert np.abs(z).max() < 1.0, (mode, point, np.abs(z).max())


@SLOW
def test_a_faster_force_filter_destabilises_the_loop_through_the_cut(loops):
    """
    The limit on the filter: at 1000 rad/s the truth loop is unstable in the cut.

    The force grows as the tool moves into the stock (the cut deepens), the
    correction then pushes further, and the joint mode (about 100-200 rad/s,
    lightly damped) closes the loop: docs/observer_control.md.
    """
    stable = loops['truth', 'steady']
    fast = ClosedLoop(with_mode(EXACT, 'truth', force_filter_rad_s=1000.0))
    while fast.k < POINTS['steady']:
        fast.step()
    assert lin.spectral_radius(lin.analytic_loop_matrix(fast)) > 1.0
    assert lin.spectral_radius(lin.analytic_loop_matrix(stable)) < 1.0


def _steady_errors(history, scenario):
    model = RobotModel(scenario.robot)
    along, across = tool_errors(model, history.state[:, :2], scenario.path, history.t_s)
    window = windows_of(scenario, history.t_s)
    mask = (history.t_s >= window['steady_cut'][0]) & (history.t_s <= window['steady_cut'][1])
    return along, across, mask, window


@pytest.fixture(scope='module')
def short_runs():
    """1.5 s of each mode (entry and 0.8 s of steady cut), exact and quantized."""
    out = {}
    for case in ('exact', 'quantized_exact_speed'):
        base = replace(SCENARIO, encoder_case=case, duration_s=1.5)
        for mode in ('none', 'truth', 'estimated'):
            out[case, mode] = simulate(with_mode(base, mode))
    # the compliance check needs it with exact measurements only
    out['exact', 'truth_no_dynamics'] = simulate(with_mode(
        replace(EXACT, duration_s=1.5), 'truth', inverse_dynamics=False))
    return out


@SLOW
def test_without_inverse_dynamics_what_is_left_is_the_compliance_of_the_motion(short_runs):
    """
    Truth correction of the force alone: the tool lags by J K^-1 (D qdd + H + f_q qd).

    The static compliance analysis of the uncompensated terms predicts the mean tool
    error over the steady cut; with the inverse dynamics fed forward it goes.
    """
    scenario = replace(EXACT, duration_s=1.5)
    model = RobotModel(scenario.robot)
    history = short_runs['exact', 'truth_no_dynamics']
    along, across, mask, _ = _steady_errors(history, scenario)
    t = history.t_s[mask]
    deflection = np.array([link_deflection(model, *joint_reference_with_acceleration(
        model, scenario.path, float(ti)), (0.0, 0.0)) for ti in t])
    q = history.state[mask, :2]
    predicted = np.einsum('nij,nj->ni', jacobian_array(model, q), -deflection)
    ex, ey = scenario.path.line_direction
    predicted_along = predicted[:, 0] * ex + predicted[:, 1] * ey
    assert np.mean(along[mask]) == pytest.approx(np.mean(predicted_along), rel=0.05)
    full = short_runs['exact', 'truth']
    along_full, _, mask_full, _ = _steady_errors(full, scenario)
    assert abs(np.mean(along_full[mask_full])) < 0.05 * abs(np.mean(predicted_along))


@SLOW
@pytest.mark.parametrize('case', ['exact', 'quantized_exact_speed'])
def test_the_estimated_correction_comes_within_a_factor_of_the_truth_bound(short_runs, case):
    """Entry: within 1.5 x the truth bound; steady cut: both below the goal (2e-5 m)."""
    scenario = replace(SCENARIO, encoder_case=case, duration_s=1.5)
    errors = {}
    for mode in ('none', 'truth', 'estimated'):
        along, across, mask, window = _steady_errors(short_runs[case, mode], scenario)
        t = short_runs[case, mode].t_s
        entry = (t >= window['entry'][0]) & (t <= window['entry'][1])
        errors[mode] = {'entry': max(np.abs(along[entry]).max(), np.abs(across[entry]).max()),
                        'steady': max(np.abs(along[mask]).max(), np.abs(across[mask]).max())}
    assert errors['estimated']['entry'] <= 1.5 * errors['truth']['entry']
    assert errors['estimated']['steady'] <= 2e-5 and errors['truth']['steady'] <= 2e-5
    # the paper's loop: the joint deflection, 30 times more
    assert errors['none']['steady'] > 30 * errors['estimated']['steady']


def _switched_torques(blend_s: float, switch_at: int = 10000, steps: int = 10600):
    """Torques of a loop in the steady cut switched from none to estimated at step 1 s."""
    loop = ClosedLoop(replace(SCENARIO, duration_s=1.1))
    out = []
    for k in range(steps):
        if blend_s and k == switch_at:
            loop.correction.set_params(replace(loop.correction.params, mode='estimated',
                                               blend_s=blend_s))
        out.append(loop.step()[4])
    return np.abs(np.diff(np.asarray(out)[switch_at - 10:], axis=0)).max()


def test_switching_the_correction_on_is_bumpless():
    """The blended switch moves the torque like the running loop does; a jump would not."""
    running = _switched_torques(0.0)          # no switch: quantization moves the torque
    blended = _switched_torques(0.05)
    abrupt = _switched_torques(1e-4)          # the whole offset in one step
    assert blended < 5.0 * running
    assert abrupt > 100.0 * running


def test_bad_correction_values_are_refused_by_name():
    for field, value, words in (('mode', 'estimate', 'mode'),
                                ('force_filter_rad_s', -1.0, 'force_filter_rad_s'),
                                ('blend_s', 0.0, 'blend_s'),
                                ('inverse_dynamics', 'yes', 'inverse_dynamics')):
        with pytest.raises(ValueError, match=words):
            CorrectionParams.from_dict({field: value})


def test_in_mode_none_the_other_correction_parameters_change_nothing():
    """No correction, whatever its other parameters: the references are the paper's."""
    base = replace(SCENARIO, duration_s=0.62)
    other = with_mode(base, 'none', force_filter_rad_s=50.0, inverse_dynamics=False)
    a, b = simulate(base), simulate(other)
    for field in ('state', 'gamma_m', 'est_force', 'q_ref'):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
