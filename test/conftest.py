"""Shared fixtures: one small recorded bag per test session, made by the real runner."""

import pytest
from run_helpers import record


@pytest.fixture(scope='session')
def recorded_bag(tmp_path_factory):
    """Record 0.62 s of the paper scenario (first contact, 90 ms of cut) through the graph."""
    bag, _ = record(tmp_path_factory.mktemp('recorded') / 'paper_short', 0.62)
    return bag
