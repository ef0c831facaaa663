"""Shared fixtures: one small recorded bag per test session, made by the real runner."""

import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='session')
def recorded_bag(tmp_path_factory):
    """Record 0.62 s of the paper scenario (first contact, 90 ms of cut) through the graph."""
    bag = tmp_path_factory.mktemp('recorded') / 'paper_short'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    result = subprocess.run(
        [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
         '--duration', '0.62', '--no-report', '--timeout', '200'],
        capture_output=True, text=True, timeout=260, env=env, cwd=REPO)
    assert result.returncode == 0, result.stderr[-3000:]
    return bag
