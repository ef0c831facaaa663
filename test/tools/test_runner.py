"""Runner pieces that need no graph: domain leases, shm clean-up, overrides."""

from cli_helpers import IdleExecutor, IdleProgress
import yaml

from flexjoint_ros.tools import domains, run_watch, runner


def test_two_leases_never_share_a_domain():
    leases = [runner.free_domain_id() for _ in range(5)]
    try:
        domains = [lease.domain for lease in leases]
        assert len(set(domains)) == len(domains)
        assert runner.DomainLease.try_acquire(domains[0]) is None
    finally:
        for lease in leases:
            lease.release()
    again = runner.DomainLease.try_acquire(domains[0])
    assert again is not None
    again.release()


def test_busy_ports_exclude_their_domain(monkeypatch):
    domain = 17
    monkeypatch.setattr(domains, 'busy_udp_ports', lambda: {7400 + 250 * domain + 11})
    leases = [runner.free_domain_id() for _ in range(20)]
    try:
        assert domain not in {lease.domain for lease in leases}
    finally:
        for lease in leases:
            lease.release()


def test_overrides_carry_the_run_description(tmp_path):
    path, info = runner.build_run(None, tmp_path / 'bag', 0.5, wait_subscribers=2)
    doc = yaml.safe_load(path.read_text())
    # sections that reach each node in any namespace
    assert doc['/**/plant_simulator']['ros__parameters']['scenario.duration_s'] == 0.5
    assert 'estimated_wrench=4' in doc['/**/observer']['ros__parameters'][
        'expected_subscribers']
    recorder = doc['/**/bag_recorder']['ros__parameters']
    assert recorder['bag_path'] == str(tmp_path / 'bag')
    parsed = yaml.safe_load(info)
    assert parsed['node_parameters']['plant_simulator']['scenario.duration_s'] == 0.5
    assert parsed['node_parameters']['observer']['observer.a'] == 2000.0
    custom = yaml.safe_load(recorder['custom_data_yaml'])
    assert custom['flexjoint_ros.run_info'] == info


def test_a_recorder_left_waiting_after_the_plant_exits_fails_the_run(monkeypatch):
    monkeypatch.setattr(run_watch, 'RECORDER_AFTER_PLANT_S', 0.2)
    codes = {name: None for name in runner.NODE_NAMES}
    codes[runner.PLANT] = 0
    failure = run_watch.watch(IdleExecutor(), IdleProgress(), 5.0, lambda: codes)
    assert failure == 'bag_recorder did not finish within 0.2 s of plant_simulator exiting'


def test_a_run_ends_when_the_recorder_has_finished():
    codes = {name: 0 for name in runner.NODE_NAMES}
    assert run_watch.watch(IdleExecutor(), IdleProgress(), 5.0, lambda: codes) is None


def test_a_failed_run_names_what_its_bag_lacks(tmp_path):
    """The recorder's run summary is read back into the run's error."""
    from flexjoint_ros.bag import BagWriter
    summary = {'ended': 'finished', 'steps': 8001, 'complete': False,
               'missing': {'/plant/motor_states': {'recorded': 3752, 'expected': 8001}},
               'dropped': {}, 'duplicates': {}}
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/plant/motor_states', 'sensor_msgs/msg/JointState')
        writer.set_custom_data('flexjoint_ros.run_summary', yaml.safe_dump(summary))
    assert runner._incomplete_bag(tmp_path / 'bag') == (
        '; bag incomplete: /plant/motor_states has 3752 of 8001 samples')
    assert runner._incomplete_bag(tmp_path / 'no_bag') == ''


class _Graph:
    """Stands for the runner's node: what discovery shows of the other host."""

    def __init__(self, names):
        self.names = names

    def get_node_names_and_namespaces(self):
        return self.names

    def count_publishers(self, topic):
        return 0


class _FarProgress:
    namespace = '/robot1'

    def __init__(self, names, state):
        self.node, self.state = _Graph(names), state


def test_the_far_part_ends_when_the_plant_and_recorder_leave(capsys):
    progress = _FarProgress([('plant_simulator', '/robot1'), ('bag_recorder', '/robot1')],
                            {'state': 'running'})
    assert run_watch.remote_end(progress, {}) == (False, None)
    progress.node.names = [('plant_simulator', '/robot2')]    # another robot's: not ours
    assert run_watch.remote_end(progress, {}) == (True, None)
    assert 'left the graph' in capsys.readouterr().err


def test_the_far_part_does_not_wait_for_ever_for_a_lost_goodbye(monkeypatch, capsys):
    """After run_state finished, the recorder has drained or failed within the bound."""
    monkeypatch.setattr(run_watch, 'RECORDER_AFTER_PLANT_S', 0.2)
    progress = _FarProgress([('bag_recorder', '/robot1')], {'state': 'finished'})
    assert run_watch.remote_end(progress, {}) == (False, None)
    assert 'still seen: node bag_recorder' in capsys.readouterr().err
    progress.finished_at -= 0.3
    assert run_watch.remote_end(progress, {}) == (True, None)
    assert 'discovery still shows node bag_recorder' in capsys.readouterr().err


def test_the_dry_run_of_a_namespaced_graph_prints_no_node_info(tmp_path, capfd):
    """The preflight quiets each node's logger by its full name (robot1.bag_recorder)."""
    from run_helpers import leased_domain_id

    from flexjoint_ros.tools.preflight import check_run, logger_name
    assert logger_name('observer', ['--ros-args', '-r', '__ns:=/cell/robot1']) == \
        'cell.robot1.observer'
    assert logger_name('observer', ['--ros-args']) == 'observer'
    overrides, _ = runner.build_run(None, tmp_path / 'bag', 0.01, wait_subscribers=0,
                                  namespace='/robot1')
    check_run(lambda node: runner.node_arguments(node, None, overrides, '/robot1'),
              tmp_path / 'bag', leased_domain_id())
    err = capfd.readouterr().err
    assert 'recording' not in err and 'closed bag' not in err, err
    assert not (tmp_path / 'bag').exists()
