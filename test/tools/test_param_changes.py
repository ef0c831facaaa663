"""Which recorded change becomes which observer retune (tools/param_changes.py)."""

import numpy as np

from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.tools.param_changes import describe, observer_retunes

STAMPS_NS = np.arange(0, 1_000_001, 100_000)   # 11 steps of 100 us


def change(node, stamp_ns, **parameters):
    return {'node': node, 'applies_from_stamp_ns': stamp_ns, 'parameters': parameters}


def test_each_observer_change_applies_at_the_sample_of_its_stamp_and_accumulates():
    start = ObserverParams()
    at_start, retunes, used = observer_retunes([
        change('observer', 300_000, **{'observer.a': 1500.0}),
        change('axis_controller', 400_000, **{'controller.velocity_damping_ratio': [1.0, 1.0]}),
        change('observer', 700_000, **{'observer.G': 2.0}),
    ], start, STAMPS_NS)
    assert at_start == start
    assert retunes == [(3, ObserverParams(a=1500.0)), (7, ObserverParams(a=1500.0, G=2.0))]
    assert [c['node'] for c in used] == ['observer', 'observer']


def test_a_change_before_the_first_estimate_is_the_start_and_one_after_the_last_is_left_out():
    at_start, retunes, used = observer_retunes([
        change('observer', None, **{'observer.a': 1000.0}),
        change('observer', 0, **{'observer.G': 3.0}),
        change('observer', 1_100_000, **{'observer.a': 9000.0}),
    ], ObserverParams(), STAMPS_NS)
    assert at_start == ObserverParams(a=1000.0, G=3.0)
    assert retunes == []
    assert len(used) == 2


def test_describe_names_node_time_and_values():
    assert describe(change('observer', 50_100_000, **{'observer.a': 1500.0})) == \
        'observer from t = 0.0501 s: observer.a = 1500.0'
    assert describe(change('process_force', None, **{'milling.teeth': 3})) == \
        'process_force from the start: milling.teeth = 3'
