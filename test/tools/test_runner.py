"""Runner pieces that need no graph: domain leases, shm clean-up, overrides."""

import yaml

from flexjoint_ros.tools import runner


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
    monkeypatch.setattr(runner, 'busy_udp_ports', lambda: {7400 + 250 * domain + 11})
    leases = [runner.free_domain_id() for _ in range(20)]
    try:
        assert domain not in {lease.domain for lease in leases}
    finally:
        for lease in leases:
            lease.release()


def test_overrides_carry_the_run_description(tmp_path):
    path, info = runner.build_run(None, tmp_path / 'bag', 0.5, wait_subscribers=2)
    doc = yaml.safe_load(path.read_text())
    assert doc['plant_simulator']['ros__parameters']['scenario.duration_s'] == 0.5
    assert 'estimated_wrench=3' in doc['observer']['ros__parameters']['expected_subscribers']
    recorder = doc['bag_recorder']['ros__parameters']
    assert recorder['bag_path'] == str(tmp_path / 'bag')
    parsed = yaml.safe_load(info)
    assert parsed['node_parameters']['plant_simulator']['scenario.duration_s'] == 0.5
    assert parsed['node_parameters']['observer']['observer.a'] == 2000.0
    custom = yaml.safe_load(recorder['custom_data_yaml'])
    assert custom['flexjoint_ros.run_info'] == info
