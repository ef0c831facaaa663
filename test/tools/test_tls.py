"""
``flexjoint certs`` and the TLS profiles of a split graph (ros/tls.py), without a graph.

The certificates are checked by ``openssl verify``, an independent verifier: each host's
chains to the run CA for both TLS roles and names its address; one of another CA does
not. The profiles are parsed as XML: TCPv4 with TLS only, and every pair of the graph's
participants connected exactly once (two that connect to each other refuse each other's
link for ever). The refusals are one line, exit status 2, before any process.
"""

import itertools
import subprocess
import xml.etree.ElementTree as ElementTree

from cli_helpers import cli
import pytest

from flexjoint_ros.ros import run_key, tls
from flexjoint_ros.tools.certs import make_certs

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
HOSTS = ('a=127.0.100.1', 'b=127.0.100.2')
DOMAIN = 42


@pytest.fixture(scope='module')
def certs(tmp_path_factory):
    root = tmp_path_factory.mktemp('certs') / 'run'
    make_certs(root, HOSTS, days=2)
    return root


def verify(ca, cert, purpose: str) -> subprocess.CompletedProcess:
    return subprocess.run(['openssl', 'verify', '-CAfile', str(ca), '-purpose', purpose,
                           str(cert)], capture_output=True, text=True, timeout=30)


def test_each_host_certificate_chains_to_the_run_ca_for_both_roles(certs, tmp_path):
    for name, address in (h.split('=') for h in HOSTS):
        host = certs / name
        for purpose in ('sslserver', 'sslclient'):
            result = verify(host / tls.CA_FILE, host / tls.CERT_FILE, purpose)
            assert result.returncode == 0, result.stdout + result.stderr
        text = subprocess.run(['openssl', 'x509', '-in', str(host / tls.CERT_FILE), '-noout',
                               '-subject', '-ext', 'subjectAltName'], capture_output=True,
                              text=True, check=True).stdout
        assert f'CN = {name}' in text and f'IP Address:{address}' in text, text
        assert (host / tls.KEY_FILE).stat().st_mode & 0o077 == 0
        assert tls.TlsHost(host).address == address
    assert not any((certs / name / 'ca.key').exists() for name in ('a', 'b'))
    # a certificate of another CA is not one of this run's
    other = tmp_path / 'other'
    make_certs(other, ['a=127.0.100.1'], days=2)
    result = verify(certs / 'a' / tls.CA_FILE, other / 'a' / tls.CERT_FILE, 'sslclient')
    assert result.returncode != 0


def test_every_host_signs_with_one_run_key_only_its_user_reads(certs, tmp_path):
    """The parts of a split run share one key: otherwise each drops the other's run_state."""
    keys = {tls.TlsHost(certs / name).run_key for name in ('a', 'b')}
    assert len(keys) == 1 and run_key.parse_key(keys.pop())
    assert all((certs / n / tls.RUN_KEY_FILE).stat().st_mode & 0o077 == 0 for n in 'ab')
    other = tmp_path / 'other'
    make_certs(other, ['a=127.0.100.1'], days=2)
    assert tls.TlsHost(other / 'a').run_key != tls.TlsHost(certs / 'a').run_key


def participants(certs) -> list:
    """Return (slot, host index, own (address, port), peers) of every participant."""
    out = []
    for name in ('a', 'b'):
        host = tls.TlsHost(certs / name)
        for slot in tls.SLOTS.values():
            root = ElementTree.fromstring(host.profile(DOMAIN, slot))
            transport = root.find('f:transport_descriptors/f:transport_descriptor', NS)
            assert transport.find('f:type', NS).text == 'TCPv4'
            assert transport.find('f:tls/f:verify_file', NS).text == str(
                (certs / name / tls.CA_FILE).resolve())
            rtps = root.find('f:participant/f:rtps', NS)
            assert rtps.find('f:useBuiltinTransports', NS).text == 'false'   # no UDP, no SHM
            assert rtps.find('f:participantID', NS).text == str(slot)
            own = (transport.find('f:interfaceWhiteList/f:address', NS).text,
                   int(transport.find('f:listening_ports/f:port', NS).text))
            peers = {(loc.find('f:address', NS).text, int(loc.find('f:physical_port', NS).text))
                     for loc in rtps.findall('f:builtin/f:initialPeersList/f:locator/f:tcpv4',
                                             NS)}
            out.append((slot, host.index, own, peers))
    return out


def test_every_pair_of_participants_is_connected_once(certs):
    table = participants(certs)
    owns = [own for _, _, own, _ in table]
    assert len(set(owns)) == len(owns)          # one port per participant and host
    for (_, _, own_p, peers_p), (_, _, own_q, peers_q) in itertools.combinations(table, 2):
        assert (own_q in peers_p) + (own_p in peers_q) == 1, (own_p, own_q)
    assert all(own not in peers for _, _, own, peers in table)
    assert max(port for _, port in owns) == tls.participant_port(DOMAIN, len(tls.SLOTS) - 1)
    assert tls.participant_port(232, len(tls.SLOTS) - 1) < 65536


def test_openssl_conf_requires_the_peer_certificate():
    lines = tls.openssl_conf_text().splitlines()
    assert 'VerifyMode = Peer,Require' in lines


@pytest.mark.parametrize('hosts, words', [
    (['a=127.0.100.1', 'b=127.0.100.1'], ('address 127.0.100.1 given twice',)),
    (['a=host.example'], ('--hosts a=host.example', 'IPv4')),
    (['a b=127.0.100.1'], ('letters, digits',)),
])
def test_certs_refuses_bad_hosts_in_one_line(tmp_path, hosts, words):
    with pytest.raises(ValueError) as refused:
        make_certs(tmp_path / 'c', hosts)
    for word in words:
        assert word in str(refused.value)
    assert '\n' not in str(refused.value)
    assert not (tmp_path / 'c').exists()


def test_certs_refuses_an_existing_directory(tmp_path):
    with pytest.raises(ValueError, match='exists: certs makes a new CA in a new directory'):
        make_certs(tmp_path, HOSTS[:1])


def test_a_split_graph_over_the_network_without_certificates_is_refused(tmp_path):
    bag = tmp_path / 'bag'
    result = cli('run', '--bag', bag, '--duration', '0.01', '--no-report', '--domain-id', 17,
                 '--nodes', 'plant_simulator,bag_recorder', '--discovery', 'subnet')
    assert result.returncode == 2, result.stderr[-2000:]
    assert result.stderr.strip() == (
        'flexjoint run: --nodes with --discovery subnet: a graph split over the network runs '
        'only over authenticated links; give --certs DIR/HOST (made by `flexjoint certs`) '
        'instead of --discovery subnet')
    assert not bag.exists()


@pytest.mark.parametrize('certs_dir, extra, words', [
    ('no/such/dir', {}, '--certs no/such/dir: no ca.pem there'),
    ('.', {'discovery': 'subnet'}, '--certs with --discovery subnet'),
    ('.', {'single_process': True}, '--certs with --single-process or --foxglove'),
])
def test_certs_are_refused_where_they_cannot_work(tmp_path, certs_dir, extra, words):
    from flexjoint_ros.tools.runner import run_graph
    with pytest.raises(ValueError, match=words):
        run_graph(bag_path=tmp_path / 'bag', domain_id=17, certs=certs_dir,
                  nodes=['plant_simulator', 'bag_recorder'], **extra)
    assert not (tmp_path / 'bag').exists()
