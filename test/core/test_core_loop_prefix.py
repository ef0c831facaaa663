"""
A shorter paper run is the first steps of a longer one (conftest.paper_loop relies on it).

``scenario.duration_s`` only sets the number of steps of core/simulation.py's loop: no
part of the loop (path, controller, observer, correction) reads it.
"""

import dataclasses

import numpy as np

from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario


def test_a_short_run_is_the_head_of_the_shared_run(paper_loop):
    scenario, head = paper_loop(0.03)
    own = simulate(load_scenario(overrides={'duration_s': 0.03}))
    assert len(head) == len(own) == 301
    assert head.stamp_ns[-1] == 300 * 100_000
    assert scenario.run_duration_s == 0.03
    for field in dataclasses.fields(own):
        ours, theirs = getattr(head, field.name), getattr(own, field.name)
        assert np.array_equal(ours, theirs), field.name
