"""
Shared fixtures: small recorded bags per test session, made by the real runner.

Each graph run costs 10-15 s of wall time on 2 cores, so modules that need the same
run (same scenario, duration and options) share one here instead of recording their
own, and the pytest workers share it too (:func:`once_per_run`). The bags are read-only:
a test that writes into a bag's directory copies it first.
The in-process paper loop is shared the same way (:func:`paper_loop`).
"""

import dataclasses
import fcntl
import os
import pickle

import pytest
from run_helpers import record, SINGLE_PROCESS

RECORDED_S = 0.7            # sim time of recorded_run
# The bags recorded through the graph for the session: a test
# using one is marked ``graph`` here, so that none runs in make test-fast by mistake.
GRAPH_FIXTURES = {'recorded_run', 'recorded_bag', 'short_recorded_run'}
# The longest paper loop a core test needs (test_tracking's steady cut ends at 1.2 s).
PAPER_LOOP_S = 1.2


# -- soak: tests whose pass rests on a wall-clock margin (docs/decisions.md, "Flaky") -----
# Deselected from every run but ``make soak`` (``pytest --soak``, which runs only them): a
# loaded machine may fail them without a fault, and a suite that can fail so decides
# nothing. Each says in a comment which margin it holds.
def pytest_addoption(parser):
    parser.addoption('--soak', action='store_true',
                     help='run only the tests marked soak (wall-clock margins)')


def pytest_configure(config):
    config.addinivalue_line('markers', 'soak: holds a wall-clock margin; only make soak')


def pytest_collection_modifyitems(config, items):
    """Mark ``graph`` every test that uses a recorded bag; keep soak tests for --soak only."""
    for item in items:
        if GRAPH_FIXTURES.intersection(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.graph)
    soak = config.getoption('--soak')
    keep = [item for item in items if (item.get_closest_marker('soak') is not None) == soak]
    dropped = [item for item in items if item not in keep]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep


def once_per_run(tmp_path_factory, name: str, make):
    """
    Return ``make(directory)``, made once for the whole pytest run, every xdist worker's.

    A session fixture runs once per worker; a graph run is the same run in each, so the
    first worker to get here makes it under a file lock, in the run's shared temporary
    directory, and the others read its pickled result. A failed ``make`` leaves nothing:
    the next worker tries again and fails the same way.
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get('PYTEST_XDIST_WORKER'):
        root = root.parent          # <run>/popen-gwN: the run's directory is shared
    done = root / f'{name}.pickle'
    with open(root / f'{name}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if done.exists():
            return pickle.loads(done.read_bytes())
        directory = root / name
        directory.mkdir(exist_ok=True)
        value = make(directory)
        done.write_bytes(pickle.dumps(value))
        return value


@pytest.fixture(scope='session')
def recorded_run(tmp_path_factory):
    """
    Record 0.7 s of the paper scenario through the graph: every window holds samples.

    First contact is at 0.53 s, steady_cut starts at 0.695 s. Return (bag,
    CompletedProcess of the run): the run's stdout holds the paper table. test_graph,
    test_report_and_replay, test_sweep and test_injection (its clean run is this bag's
    first 0.5 s) share it.
    """
    return once_per_run(tmp_path_factory, 'recorded',
                        lambda directory: record(directory / 'paper_0p7', RECORDED_S))


@pytest.fixture(scope='session')
def recorded_bag(recorded_run):
    """Return the bag of :func:`recorded_run`."""
    return recorded_run[0]


@pytest.fixture(scope='session')
def short_recorded_run(tmp_path_factory):
    """
    Record 0.3 s of the paper scenario (no cut yet); return (bag, CompletedProcess).

    In one process (run_helpers.SINGLE_PROCESS): its users read the bag and the runner's
    own lines; :func:`recorded_run` is the multi-process one.
    """
    return once_per_run(tmp_path_factory, 'recorded_short',
                        lambda directory: record(directory / 'short', 0.3, *SINGLE_PROCESS))


@pytest.fixture(scope='session')
def paper_loop(tmp_path_factory):
    """
    Return ``until(duration_s) -> (scenario, History)``: the paper loop cut to that length.

    The loop is simulated once, to :data:`PAPER_LOOP_S` (about 4 s of CPU); a shorter run
    is its first steps, since ``duration_s`` sets only the number of steps
    (core/simulation.py; test_core_loop_prefix.py proves it on a short run).
    """
    from flexjoint_ros.core.simulation import simulate
    from flexjoint_ros.core.timebase import ns_to_s, period_ns
    from flexjoint_ros.param_files import load_scenario
    history = once_per_run(tmp_path_factory, 'paper_loop', lambda _: simulate(
        load_scenario(overrides={'duration_s': PAPER_LOOP_S})))

    def until(duration_s: float) -> tuple:
        if duration_s > PAPER_LOOP_S:
            raise ValueError(f'duration_s must be <= {PAPER_LOOP_S}, got {duration_s}')
        scenario = load_scenario(overrides={'duration_s': duration_s})
        # the step count of simulate(scenario)
        dt_s = ns_to_s(period_ns(scenario.control_period_s))
        return scenario, head(history, int(round(scenario.run_duration_s / dt_s)) + 1)
    return until


def head(history, n_steps: int):
    """Return the first ``n_steps`` rows of every array of a History."""
    return dataclasses.replace(history, **{
        f.name: getattr(history, f.name)[:n_steps] for f in dataclasses.fields(history)
        if getattr(history, f.name) is not None})


@pytest.fixture
def kept_figures(monkeypatch):
    """{name: matplotlib figure} of every figure plots.write_figures writes, kept open."""
    from flexjoint_ros.tools import plots
    figures = {}
    finish = plots._finish

    def keep(fig, out_dir, name):
        figures[name] = fig
        return finish(fig, out_dir, name)
    monkeypatch.setattr(plots, '_finish', keep)
    monkeypatch.setattr(plots.plt, 'close', lambda fig: None)   # keep them for the checks
    return figures
