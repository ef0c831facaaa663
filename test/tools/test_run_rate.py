"""``flexjoint run --rate R``: the lockstep paced to R x real time, and a warning when behind."""

import re

import pytest
from run_helpers import record

pytestmark = pytest.mark.graph

LOG_TIME = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[plant_simulator\]: (all nodes ready|finished)')


def stepping_wall_s(stderr: str) -> float:
    times = {m.group(2): float(m.group(1)) for m in LOG_TIME.finditer(stderr)}
    return times['finished'] - times['all nodes ready']


def test_paced_run_never_runs_ahead_of_its_rate(tmp_path):
    # 0.01 s of sim time at 0.005 x real time: 2 s of wall time at least, whatever the load
    # (the plant holds each step until its paced time; a loaded machine only adds to it)
    bag, result = record(tmp_path / 'paced', 0.01, '--rate', '0.005')
    assert 1.95 <= stepping_wall_s(result.stderr), result.stderr[-2000:]


@pytest.mark.soak
def test_paced_run_takes_sim_time_over_rate(tmp_path):
    # Soak: the upper bound and the missing warning hold a wall-clock margin (a step 0.1 s
    # late warns; 2 s of slack on the whole) that a loaded machine can take away.
    bag, result = record(tmp_path / 'paced', 0.01, '--rate', '0.005')
    assert 1.95 <= stepping_wall_s(result.stderr) < 4.0, result.stderr[-2000:]
    assert 'falling behind' not in result.stderr


def test_a_rate_the_graph_cannot_hold_is_warned_about(tmp_path):
    bag, result = record(tmp_path / 'fast', 0.1, '--rate', '1')
    assert 'falling behind --rate 1' in result.stderr, result.stderr[-2000:]
