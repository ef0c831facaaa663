"""
Shared fixtures: small recorded bags per test session, made by the real runner.

Each graph run costs 10-15 s of wall time on 2 cores, so modules that need the same
run (same scenario, duration and options) share one here instead of recording their
own. The bags are read-only: a test that writes into a bag's directory copies it first.
"""

import pytest
from run_helpers import record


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
    soak = config.getoption('--soak')
    keep = [item for item in items if (item.get_closest_marker('soak') is not None) == soak]
    dropped = [item for item in items if item not in keep]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep


@pytest.fixture(scope='session')
def recorded_run(tmp_path_factory):
    """
    Record 0.62 s of the paper scenario (first contact, 90 ms of cut) through the graph.

    Return (bag, CompletedProcess of the run): the run's stdout holds the paper table.
    """
    return record(tmp_path_factory.mktemp('recorded') / 'paper_short', 0.62)


@pytest.fixture(scope='session')
def recorded_bag(recorded_run):
    """Return the bag of :func:`recorded_run`."""
    return recorded_run[0]


@pytest.fixture(scope='session')
def short_recorded_run(tmp_path_factory):
    """Record 0.3 s of the paper scenario (no cut yet); return (bag, CompletedProcess)."""
    return record(tmp_path_factory.mktemp('recorded_short') / 'short', 0.3)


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
