"""
The visualizer in a real run: its recorded markers draw the recorded truth, frame by frame.

The session's 0.62 s graph run (test/conftest.py) has the visualizer, as every run does
by default. Its bag is read with mcap's own ROS 2 decoder (not ours), and every marker
frame is compared with the geometry of the truth and the estimate recorded at the same
stamp: an arm that lags, a wrong arrow scale or a frame from another stamp fails.
"""

import math

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from flexjoint_ros.bag import reader
from flexjoint_ros.core import scene
from flexjoint_ros.core.robot import RobotModel
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.bagdata import scenario_of

FRAME_NS = 20_000_000        # config/visualizer.yaml: 50 Hz of sim time
SCALE_M_PER_N = 1e-3


def _decoded(bag, topic):
    (path,) = list(bag.glob('*.mcap'))
    with open(path, 'rb') as f:
        mcap = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in mcap.iter_decoded_messages(topics=[topic])]


@pytest.fixture(scope='module')
def frames(recorded_bag):
    markers = _decoded(recorded_bag, '/' + topics.VISUALIZATION_MARKERS)
    poses = _decoded(recorded_bag, '/' + topics.VISUALIZATION_TOOL_POSE)
    return markers, poses


def _by_stamp(data: dict) -> dict:
    return {int(s): i for i, s in enumerate(data['stamp_ns'])}


def test_every_marker_frame_draws_the_recorded_truth_and_estimate_of_its_stamp(
        recorded_bag, frames):
    markers, poses = frames
    model = RobotModel(scenario_of(recorded_bag).robot)
    truth = reader.read_joint_states(recorded_bag, '/' + topics.PLANT_JOINT_STATES)
    estimate = reader.read_joint_states(recorded_bag, '/' + topics.OBSERVER_JOINT_STATES)
    force = reader.read_wrenches(recorded_bag, '/' + topics.PROCESS_WRENCH)
    force_hat = reader.read_wrenches(recorded_bag, '/' + topics.ESTIMATED_WRENCH)
    rows = [_by_stamp(d) for d in (truth, estimate, force, force_hat)]
    # a best-effort reader may lose a frame, never invent one: the most are there
    n_grid = int(truth['stamp_ns'][-1]) // FRAME_NS + 1
    assert n_grid // 2 <= len(markers) <= n_grid
    stamps = [t for t, _ in markers]
    assert stamps == sorted(set(stamps)) and all(t % FRAME_NS == 0 for t in stamps)
    cut = 0
    for stamp, array in markers:
        by_ns = {m.ns: m for m in array.markers}
        assert {m.header.frame_id for m in array.markers} == {'base_link'}
        assert all(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp
                   for m in array.markers)
        i, j, k, m = (r[stamp] for r in rows)
        for ns, q in (('arm', truth['position'][i]), ('arm_estimated', estimate['position'][j])):
            drawn = [(p.x, p.y) for p in by_ns[ns].points]
            np.testing.assert_allclose(drawn, scene.arm_points(model, tuple(q)), rtol=0,
                                       atol=1e-12)
        tool = scene.arm_points(model, tuple(truth['position'][i]))[2]
        for ns, f in (('force', force['force'][k][:2]), ('force_estimated',
                                                          force_hat['force'][m][:2])):
            tail, head = by_ns[ns].points
            assert (tail.x, tail.y) == pytest.approx(tool, abs=1e-12)
            assert ((head.x - tail.x) / SCALE_M_PER_N, (head.y - tail.y) / SCALE_M_PER_N) \
                == pytest.approx(tuple(f), abs=1e-6)
            cut += math.hypot(*f) > 10.0
        trace = [(p.x, p.y) for p in by_ns['trace'].points]
        assert trace[-1] == pytest.approx(tool, abs=1e-12)
    assert cut, 'no frame of the 0.62 s run shows a cutting force over 10 N'
    _frames_recorded([t for t, _ in poses], stamps)
    for (stamp, pose), (_, array) in zip(poses, markers):
        arm = {m.ns: m for m in array.markers}['arm'].points[-1]
        assert (pose.pose.position.x, pose.pose.position.y) == (arm.x, arm.y)
        assert pose.header.frame_id == 'base_link'


def test_the_static_markers_draw_the_scenarios_stock_and_path(recorded_bag, frames):
    markers, _ = frames
    scenario = scenario_of(recorded_bag)
    by_ns = {m.ns: m for m in markers[-1][1].markers}
    a, b = scene.path_line(scenario.path)
    np.testing.assert_allclose([(p.x, p.y) for p in by_ns['path'].points], [a, b], rtol=0,
                               atol=1e-15)
    corners = np.array(scene.stock_outline(scenario.workpiece))
    drawn = np.array([(p.x, p.y) for p in by_ns['workpiece'].points])
    assert drawn.shape == (6, 2)
    assert {tuple(c) for c in np.round(drawn, 12)} == {tuple(c) for c in np.round(corners, 12)}


def test_the_visualizer_adds_little_to_the_bag(recorded_bag):
    counts = reader.topic_counts(recorded_bag)
    assert counts['/' + topics.VISUALIZATION_MARKERS] >= 1
    (path,) = list(recorded_bag.glob('*.mcap'))
    sizes = {}
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            sizes[channel.topic] = sizes.get(channel.topic, 0) + len(message.data)
    visual = sum(v for t, v in sizes.items() if t.startswith('/visualization/'))
    # raw message bytes; the whole pass's figure, compressed, is bench/visualizer_cost.py's
    assert visual / sum(sizes.values()) < 0.10


def test_the_plot_topics_hold_the_tool_error_and_the_estimate_minus_the_truth(
        recorded_bag, frames):
    markers, _ = frames
    stamps = [t for t, _ in markers]
    scenario = scenario_of(recorded_bag)
    model = RobotModel(scenario.robot)
    truth = reader.read_joint_states(recorded_bag, '/' + topics.PLANT_JOINT_STATES)
    estimate = reader.read_joint_states(recorded_bag, '/' + topics.OBSERVER_JOINT_STATES)
    i = [_by_stamp(truth)[t] for t in stamps]
    j = [_by_stamp(estimate)[t] for t in stamps]
    errors = reader.read_joint_states(recorded_bag, '/' + topics.VISUALIZATION_Q_ERROR)
    n = _frames_recorded([int(t) for t in errors['stamp_ns']], stamps)
    for field in ('position', 'velocity', 'effort'):
        np.testing.assert_allclose(errors[field], (estimate[field][j] - truth[field][i])[:n],
                                   rtol=0, atol=1e-12)
    tool_error = _decoded(recorded_bag, '/' + topics.VISUALIZATION_TOOL_ERROR)
    n = _frames_recorded([t for t, _ in tool_error], stamps)
    from flexjoint_ros.core.metrics import tool_errors
    along, across = tool_errors(model, truth['position'][i][:n], scenario.path,
                                np.array(stamps[:n]) * 1e-9)
    np.testing.assert_allclose([m.vector.x for _, m in tool_error], along, rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.vector.y for _, m in tool_error], across, rtol=0,
                               atol=1e-12)


def _frames_recorded(recorded: list, stamps: list) -> int:
    """
    Return how many of the marker frames ``stamps`` a plot topic holds: all, or all but the last.

    The visualizer is off the lockstep and the recorder closes after the last step without
    waiting for it: beside two CPU hogs the run's last frame reached the bag on the
    markers, not on q_error. Any other gap fails.
    """
    assert recorded in (stamps, stamps[:-1]), (recorded[:3], len(recorded), len(stamps))
    return len(recorded)


def _layout_topics(layout: dict) -> set:
    """Every topic the Foxglove layout reads: the 3D panel's and each plot path's."""
    used = set()
    for panel_id, config in layout['configById'].items():
        used |= set(config.get('topics', {}))
        for path in config.get('paths', []):
            used.add(path['value'].split('.', 1)[0])
    return used


def _panels(node) -> set:
    return {node} if isinstance(node, str) else _panels(node['first']) | _panels(node['second'])


def test_the_foxglove_layout_and_the_rviz_config_read_the_bags_topics(recorded_bag):
    import json

    import yaml

    from flexjoint_ros.param_files import config_dir
    layout = json.loads((config_dir() / 'foxglove_layout.json').read_text())
    recorded = set(reader.topic_counts(recorded_bag))
    used = _layout_topics(layout)
    assert used <= recorded, used - recorded
    assert {'/visualization/markers', '/process_force/wrench', '/estimated_wrench',
            '/visualization/q_error', '/visualization/tool_error'} <= used
    assert _panels(layout['layout']) == set(layout['configById'])
    assert layout['configById']['3D!flexjoint']['followTf'] == 'base_link'
    rviz = yaml.safe_load((config_dir() / 'flexjoint.rviz').read_text())['Visualization Manager']
    assert rviz['Global Options']['Fixed Frame'] == 'base_link'
    rviz_topics = {d['Topic']['Value'] for d in rviz['Displays'] if 'Topic' in d}
    assert rviz_topics == {'/visualization/markers', '/visualization/tool_pose'} <= recorded
