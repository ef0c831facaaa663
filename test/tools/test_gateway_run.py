"""
The gateway's rules without a graph: what it may expose, its queue, and the runner's plan.

The gateway's behaviour on a network is test/ros/test_two_hosts.py's (an outsider in a
second network namespace); here the parts that decide it: the fixed list of outputs
(anything else refused in one line, by the command and by the node), the bounded queue
that drops instead of waiting, and the overrides that count the gateway among the
graph's subscribers.
"""

import pytest
from run_helpers import leased_domain_id, run_node

from flexjoint_ros.nodes.plant_simulator import DEFAULT_NODES
from flexjoint_ros.ros import gateway_link as link
from flexjoint_ros.tools.gateway_run import GATEWAY, GatewayPlan
from flexjoint_ros.tools.runner import run_graph


def test_the_default_exposes_the_estimate_alone_and_names_are_taken_with_or_without_slash():
    assert link.exposed_topics([]) == ('estimated_wrench',)
    assert link.exposed_topics(['/observer/joint_states', 'diagnostics', '/diagnostics',
                                'estimated_wrench']) == (
        'estimated_wrench', 'observer/joint_states', '/diagnostics')


@pytest.mark.parametrize('name', ['/plant/joint_states', '/axis_controller/motor_torque',
                                  '/flexjoint/run_state', '/flexjoint/parameter_changes',
                                  '/clock', '/estimated_wrenchx'])
def test_anything_but_an_output_is_refused_naming_it_and_the_choices(name):
    with pytest.raises(ValueError) as refused:
        link.exposed_topics([name])
    assert str(refused.value).startswith(f'{name}: not an output of the graph; the gateway '
                                         'exposes only /estimated_wrench, ')


def test_a_visualization_topic_needs_the_visualizer():
    assert 'visualization/markers' in link.exposed_topics(['/visualization/markers'])
    with pytest.raises(ValueError, match='no visualizer'):
        link.exposed_topics(['/visualization/markers'], visualizer=False)


def test_records_carry_the_bytes_unchanged():
    payload = bytes(range(256)) * 3
    assert link.parse_record(link.data_record(5, payload)) == ('data', 5, payload)
    assert link.parse_record(link.status_record({'/estimated_wrench': 2})) == (
        'status', {'/estimated_wrench': 2})
    with pytest.raises(ValueError, match='unknown kind'):
        link.parse_record(b'X')


def test_the_queue_refuses_beyond_its_bounds_and_flushes_in_order_until_the_socket_is_full():
    queue = link.BoundedQueue(max_frames=3, max_bytes=10)
    assert [queue.put(b'abc') for _ in range(4)] == [True, True, True, False]
    assert not link.BoundedQueue(max_frames=9, max_bytes=5).put(b'abcdef')
    sent = []

    def send(record):
        if len(sent) == 2:
            raise BlockingIOError
        sent.append(record)
    assert queue.flush(send) == 2 and len(queue) == 1 and queue.bytes == 3
    sent.clear()
    assert queue.flush(sent.append) == 1 and len(queue) == 0 and queue.bytes == 0


def test_the_plan_counts_the_gateway_among_the_subscribers_of_what_it_exposes():
    overrides = {
        'plant_simulator': {},
        'visualizer': {'expected_subscribers': ['visualization/markers=1',
                                                'visualization/tool_pose=1']},
        'observer': {'expected_subscribers': ['observer/joint_states=2',
                                              'estimated_wrench=3']}}
    plan = GatewayPlan(['/observer/joint_states', '/visualization/markers'], peers=['10.0.0.2'],
                       wait_subscribers=2)
    plan.network_domain = 42
    plan.apply(overrides, DEFAULT_NODES)
    assert overrides['observer']['expected_subscribers'] == ['observer/joint_states=3',
                                                             'estimated_wrench=4']
    assert overrides['visualizer']['expected_subscribers'] == ['visualization/markers=2',
                                                               'visualization/tool_pose=1']
    assert overrides['plant_simulator']['wait_for_nodes'] == list(DEFAULT_NODES) + [GATEWAY]
    assert overrides[GATEWAY] == {
        'expose': ['estimated_wrench', 'observer/joint_states', 'visualization/markers'],
        'network_domain_id': 42, 'network_subscribers': 2, 'network_peers': ['10.0.0.2']}


@pytest.mark.parametrize('options, start', [
    ({'discovery': 'subnet', 'expose': ['/plant/joint_states']},
     '--expose /plant/joint_states: not an output of the graph'),
    ({'expose': ['/observer/joint_states']}, '--expose needs --discovery subnet'),
    ({'discovery': 'subnet', 'single_process': True},
     '--single-process with --discovery subnet'),
])
def test_the_run_refuses_before_it_leases_a_domain_or_starts_a_process(tmp_path, options,
                                                                       start):
    with pytest.raises(ValueError) as refused:
        run_graph(bag_path=tmp_path / 'bag', **options)
    assert str(refused.value).startswith(start)
    assert not (tmp_path / 'bag').exists()


def test_the_command_says_so_in_one_line_exit_2(run, tmp_path):
    result = run('--bag', tmp_path / 'bag', '--discovery', 'subnet', '--expose', '/clock')
    assert result.returncode == 2, result.stderr[-2000:]
    assert result.stderr.strip() == (
        'flexjoint run: --expose /clock: not an output of the graph; the gateway exposes '
        'only /estimated_wrench, /observer/joint_states, /diagnostics, /visualization/markers, '
        '/visualization/tool_pose, /visualization/tool_error, /visualization/q_error')


@pytest.mark.parametrize('args, words', [
    (['-p', 'expose:=[/plant/joint_states]', '-p', 'network_domain_id:={other}'],
     ("parameter 'expose'", '/plant/joint_states: not an output')),
    ([], ("parameter 'network_domain_id'", 'got -1')),
    (['-p', 'network_domain_id:={other}', '-p', 'network_subscribers:=-1'],
     ("parameter 'network_subscribers'", 'got -1')),
])
def test_the_node_refuses_at_start(args, words):
    import rclpy
    from rclpy.context import Context

    from flexjoint_ros.nodes.gateway import GatewayNode
    from flexjoint_ros.ros.parameters import ParameterError
    domain = leased_domain_id()
    # a network domain that is not the node's own, whichever domain the lease gave
    args = [a.format(other=_other_domain(domain)) for a in args]
    context = Context()
    rclpy.init(context=context, args=[], domain_id=domain)
    try:
        with pytest.raises(ParameterError) as refused:
            GatewayNode(context=context, use_global_arguments=False,
                        cli_args=['--ros-args', *args])
    finally:
        rclpy.try_shutdown(context=context)
    for word in words:
        assert word in str(refused.value), refused.value


def _other_domain(domain: int) -> int:
    return domain + 1 if domain < 232 else domain - 1


def test_the_executable_refuses_in_one_fatal_line_exit_2():
    domain = leased_domain_id()
    result = run_node('gateway', ['--ros-args', '-p', 'expose:=[/plant/joint_states]', '-p',
                                  f'network_domain_id:={_other_domain(domain)}'], domain)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and 'FATAL' in lines[0], result.stderr
    assert "parameter 'expose': /plant/joint_states: not an output" in lines[0], lines[0]
