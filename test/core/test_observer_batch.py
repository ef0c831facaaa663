"""
BatchObserver: T tunings at once, the scalar HighGainObserver's arithmetic column by column.

The reference is a short closed-loop run of the core (ramp, first contact
and the start of the cut), observed again by the scalar observer alone for
each tuning (simulation.observe_measurements).
"""

import collections

import numpy as np
import pytest

from flexjoint_ros.core import metrics
from flexjoint_ros.core.observer import HighGainObserver, ObserverParams
from flexjoint_ros.core.observer_batch import BatchObserver, observe_batch, observe_batch_metrics
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.core.simulation import observe_measurements, simulate
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import windows_of

RTOL = 1e-12
TUNINGS = [dict(a=a, G=g) for a in (500.0, 2000.0, 5000.0) for g in (1.0, 2.0)]
# Bounds small enough that the saturations of eq. 32 act during the run.
SATURATING = [dict(a=2000.0, deflection_bound_rad=1e-4), dict(a=800.0, force_bound_n=20.0),
              dict(a=1500.0, speed_bound_rad_s=0.05)]


@pytest.fixture(scope='module')
def run():
    """Return (scenario, history, dt_s) of 0.7 s of the paper scenario: contact at 0.53 s."""
    scenario = load_scenario(overrides={'duration_s': 0.7})
    return scenario, simulate(scenario), ns_to_s(period_ns(scenario.control_period_s))


def _inputs(history):
    return history.measured_q_m, history.measured_qd_m, history.gamma_m


def _assert_close(batch, scalar):
    """Within RTOL relative of the scalar value (absolute RTOL * max|value| for zeros)."""
    scale = np.maximum(np.abs(scalar), RTOL * np.abs(scalar).max())
    assert np.all(np.abs(batch - scalar) <= RTOL * scale)


@pytest.mark.parametrize('form', ['corrected', 'literal'])
def test_batch_equals_the_scalar_observer(run, form):
    scenario, history, dt_s = run
    params = [ObserverParams(form=form, **kw) for kw in TUNINGS + SATURATING]
    est = observe_batch(*_inputs(history), params, scenario.observer_robot, dt_s)
    assert [e.shape for e in est] == [(len(params), len(history), 2)] * 3
    exact = 0
    for t, p in enumerate(params):
        ref = observe_measurements(*_inputs(history), p, scenario.observer_robot, dt_s)
        for batch, scalar in zip(est, ref):
            _assert_close(batch[t], scalar)
            exact += np.array_equal(batch[t], scalar)
    # where numpy's sin/cos are libm's (x86-64), the columns are bit for bit the scalar's
    print(f'{exact} of {3 * len(params)} estimate histories bit-identical')


def test_substeps_initial_error_and_chunk_boundaries(run):
    scenario, history, dt_s = run
    params = [ObserverParams(a=a, substeps=3) for a in (700.0, 3000.0)]
    error = (1e-3, -2e-3, 5.0, -3.0)
    est = observe_batch(*_inputs(history), params, scenario.observer_robot, dt_s,
                        initial_error=error, chunk_steps=7)
    for t, p in enumerate(params):
        ref = observe_measurements(*_inputs(history), p, scenario.observer_robot, dt_s,
                                   initial_error=error)
        for batch, scalar in zip(est, ref):
            _assert_close(batch[t], scalar)


def test_step_by_step_api_matches_the_scalar_step(run):
    scenario, history, dt_s = run
    model = RobotModel(scenario.observer_robot)
    params = [ObserverParams(a=900.0), ObserverParams(a=2500.0, G=1.5)]
    batch = BatchObserver(params, model)
    scalars = [HighGainObserver(p, model) for p in params]
    q, qd, gamma = (a.tolist() for a in _inputs(history))
    batch.reset(q[0], qd[0])
    for s in scalars:
        s.reset(q[0], qd[0])
    assert batch.z.shape == (2, 8)
    for k in range(1, 300):
        z = batch.step(q[k], qd[k], gamma[k - 1], dt_s)
        for s in scalars:
            s.step(q[k], qd[k], gamma[k - 1], dt_s)
    assert z.shape == (2, 8)
    q_hat, qd_hat, f_hat = batch.estimate()
    assert q_hat.shape == qd_hat.shape == f_hat.shape == (2, 2)
    for t, s in enumerate(scalars):
        _assert_close(z[t], np.array(s.z))
        ref_q, ref_qd, ref_f = s.estimate()
        _assert_close(f_hat[t], np.array(ref_f))
        _assert_close(q_hat[t], np.array(ref_q))


def test_metrics_path_equals_window_metrics_of_the_scalar_estimates(run):
    scenario, history, dt_s = run
    params = [ObserverParams(a=a) for a in (600.0, 2000.0, 4000.0)]
    t_s, x = history.t_s, history.state
    windows = windows_of(scenario, t_s)
    assert set(windows) == {'entry', 'steady_cut', 'whole_cut', 'before_contact'}
    rows = observe_batch_metrics(*_inputs(history), params, scenario.observer_robot, dt_s, t_s,
                                 x[:, :2], x[:, 2:4], history.force, windows, chunk_steps=500)
    assert len(rows) == len(params)
    for p, row in zip(params, rows):
        q_hat, qd_hat, f_hat = observe_measurements(*_inputs(history), p,
                                                    scenario.observer_robot, dt_s)
        for name, window in windows.items():
            ref = metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat,
                                         qd_hat, f_hat, window)
            assert list(row[name]) == list(ref)
            for key, value in ref.items():
                assert np.allclose(row[name][key], value, rtol=RTOL, atol=0.0), (name, key)


def test_cost_is_shared_by_the_batch_not_a_loop_over_tunings(run, monkeypatch):
    """
    A step is the same numpy calls, each on all T tunings at once, whatever T.

    Counted, not timed: the kernel binds numpy's functions when it is built, so
    counting wrappers bound then see every call of every step. A loop over the
    tunings would make as many calls per tuning; 1 and 64 tunings make the same.
    """
    scenario, history, dt_s = run
    model = RobotModel(scenario.observer_robot)
    calls, widths = collections.Counter(), collections.Counter()
    for name in ('subtract', 'add', 'multiply', 'divide', 'less_equal', 'count_nonzero',
                 'copyto', 'sin', 'cos'):
        def counted(*args, _function=getattr(np, name), _name=name, **kwargs):
            calls[_name] += 1
            first = args[0] if args else None
            widths[first.shape[-1] if getattr(first, 'ndim', 0) else None] += 1
            return _function(*args, **kwargs)
        monkeypatch.setattr(np, name, counted)
    counts = {}
    for size in (1, 64):
        batch = BatchObserver([ObserverParams(a=a) for a in np.geomspace(500, 5000, size)],
                              model)
        batch.reset(history.measured_q_m[0], history.measured_qd_m[0])
        calls.clear()
        widths.clear()
        for k in range(1, 40):
            batch.step(history.measured_q_m[k], history.measured_qd_m[k],
                       history.gamma_m[k - 1], dt_s)
        counts[size] = dict(calls), dict(widths)
        assert batch.z.shape == (size, 8)
    assert counts[1][0] == counts[64][0]
    assert sum(counts[1][0].values()) > 39 * 100        # the whole step runs through numpy
    # nearly every call's first operand spans the tunings (the rest are the step's data)
    assert counts[64][1].get(64, 0) >= 0.9 * sum(counts[64][1].values())


def test_structural_parameters_must_agree():
    model = RobotModel(load_scenario().observer_robot)
    with pytest.raises(ValueError, match='form must be equal across a batch'):
        BatchObserver([ObserverParams(form='corrected'), ObserverParams(form='literal')], model)
    with pytest.raises(ValueError, match='substeps must be equal'):
        BatchObserver([ObserverParams(substeps=1), ObserverParams(substeps=2)], model)
    with pytest.raises(ValueError, match='at least one'):
        BatchObserver([], model)
    with pytest.raises(ValueError, match='G must be >= 1'):
        BatchObserver([ObserverParams(G=0.5)], model)


def test_step_before_reset_is_refused():
    model = RobotModel(load_scenario().observer_robot)
    batch = BatchObserver([ObserverParams()], model)
    with pytest.raises(RuntimeError, match='reset'):
        batch.step((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 1e-4)
    with pytest.raises(RuntimeError, match='reset'):
        batch.estimate()


def test_metrics_path_with_windows_that_end_before_the_run(run):
    """Chunks after the last window are not needed (a full pass ends after its exit)."""
    scenario, history, dt_s = run
    params = [ObserverParams(a=1500.0)]
    t_s, x = history.t_s, history.state
    windows = {'early': [0.1, 0.2], 'contact': [0.53, 0.6]}
    row, = observe_batch_metrics(*_inputs(history), params, scenario.observer_robot, dt_s,
                                 t_s, x[:, :2], x[:, 2:4], history.force, windows,
                                 chunk_steps=300)
    q_hat, qd_hat, f_hat = observe_measurements(*_inputs(history), params[0],
                                                scenario.observer_robot, dt_s)
    for name, window in windows.items():
        ref = metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat, qd_hat,
                                     f_hat, window)
        for key, value in ref.items():
            assert np.allclose(row[name][key], value, rtol=RTOL, atol=0.0), (name, key)


def test_a_model_per_tuning_equals_each_model_alone(run):
    """A model-error sweep in one pass: every column is its own model's scalar observer."""
    from flexjoint_ros.core.model_error import assumed_robot
    scenario, history, dt_s = run
    errors = [{}, {'stiffness': -0.2}, {'rotor_inertia': 0.1}, {'link_mass': 0.2},
              {'joint_friction': -0.1}, {'motor_friction': 0.2}, {'stiffness': -0.2}]
    robots = [assumed_robot(scenario.observer_robot, e) for e in errors]
    params = [ObserverParams(a=a) for a in (2000.0, 2000.0, 1500.0, 2000.0, 800.0, 2000.0,
                                            3000.0)]
    initial = (1e-4, -1e-4, 2.0, -1.0)   # the start's z4 of a force depends on the model
    est = observe_batch(*_inputs(history), params, robots, dt_s, initial_error=initial,
                        chunk_steps=500)
    exact = 0
    for t, (p, robot) in enumerate(zip(params, robots)):
        ref = observe_measurements(*_inputs(history), p, robot, dt_s, initial_error=initial)
        for batch, scalar in zip(est, ref):
            _assert_close(batch[t], scalar)
            exact += np.array_equal(batch[t], scalar)
    assert not np.array_equal(est[0][0], est[0][1])       # the models do differ
    print(f'{exact} of {3 * len(params)} estimate histories bit-identical')
    windows = windows_of(scenario, history.t_s)
    x = history.state
    rows = observe_batch_metrics(*_inputs(history), params, robots, dt_s, history.t_s,
                                 x[:, :2], x[:, 2:4], history.force, windows,
                                 initial_error=initial)
    for t in range(len(params)):
        ref = metrics.window_metrics(history.t_s, x[:, :2], x[:, 2:4], history.force,
                                     est[0][t], est[1][t], est[2][t], windows['entry'])
        assert rows[t]['entry']['force_err_max_n'] == ref['force_err_max_n']
    with pytest.raises(ValueError, match='one RobotParams per tuning'):
        observe_batch(*_inputs(history), params, robots[:2], dt_s)
