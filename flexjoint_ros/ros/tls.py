"""
A graph split over hosts only over authenticated links: Fast DDS TCPv4 with TLS, mutual.

``flexjoint certs DIR --hosts NAME=ADDRESS ...`` (tools/certs.py) leaves one directory
per host, ``DIR/NAME``: ``ca.pem`` (the run CA), ``cert.pem`` and ``key.pem`` (this
host's, signed by the CA) and ``hosts.yaml`` (every host's name and address, and this
host's name). ``flexjoint run --nodes ... --certs DIR/NAME`` then gives each of its
processes a Fast DDS profile of its own (``profile_xml``):

- one TCPv4 transport, no UDP and no shared memory: nothing of the graph is on a
  datagram socket, so no multicast announcement and no packet of another participant
  is ever taken;
- bound to this host's address (``interfaceWhiteList``), listening on one port per
  participant (``participant_port``: the node's slot in a fixed table, on every host);
- TLS with the CA, this host's certificate and key, ``VERIFY_PEER``;
- initial peers: the ports of every participant before this one in (slot, host) order,
  so that each pair is connected once, by the later one (two participants that connect
  to each other at once each refused the other's link as a duplicate, for ever:
  docs/decisions.md);
- a fixed participant id (the slot), and initial peers without a logical port, so that
  Fast DDS fills it from the participant's own domain: the runner's throwaway
  preflight nodes, in a scratch domain, reach no part of the run.

Fast DDS 2.14 (the PyPI wheels) sets the verify mode of an accepted TLS link only after
its handshake, so the side that accepts never asks for the other's certificate: a
participant with none, or with one of another CA, was served everything. ``OPENSSL_CONF``
(``openssl_conf_text``) closes this: the bundled OpenSSL 1.1.1 applies its
``system_default`` section to every SSL context, and ``VerifyMode = Peer,Require``
makes the accepting side require a certificate the CA signed (docs/decisions.md has
the evidence).
"""

import ipaddress
from pathlib import Path
import re
from xml.sax.saxutils import escape

import yaml

from ..param_files import NODE_NAMES

CA_FILE = 'ca.pem'
CERT_FILE = 'cert.pem'
KEY_FILE = 'key.pem'
HOSTS_FILE = 'hosts.yaml'
RUN_KEY_FILE = 'run.key'
RUNNER = 'flexjoint_runner'
# a participant's slot: its port offset and its participant id, the same on every host
SLOTS = {name: i for i, name in enumerate(list(NODE_NAMES) + [RUNNER])}
# the TCP ports of domain d: 7400 + 250 d + 100 + slot (below 65536 up to domain 232)
PORT_OFFSET = 100
HOST_NAME = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')


def participant_port(domain_id: int, slot: int) -> int:
    """Return the TCP port a participant of ``slot`` listens on in domain ``domain_id``."""
    return 7400 + 250 * int(domain_id) + PORT_OFFSET + int(slot)


def parse_host(text: str) -> tuple:
    """Return (name, address) of ``NAME=ADDRESS`` or ``ADDRESS``; ValueError naming it."""
    name, _, address = text.rpartition('=')
    name = name or address
    try:
        address = str(ipaddress.IPv4Address(address))
    except ValueError:
        raise ValueError(f'--hosts {text}: NAME=ADDRESS or ADDRESS, the address an IPv4 '
                         'one (the TLS transport is TCPv4)') from None
    if not HOST_NAME.match(name):
        raise ValueError(f'--hosts {text}: a host name of letters, digits, _ . - only')
    return name, address


class TlsHost:
    """One host's part of a TLS run: its files, its address and every host's address."""

    def __init__(self, directory):
        self.directory = Path(directory)
        what = f'--certs {self.directory}'
        for name in (CA_FILE, CERT_FILE, KEY_FILE, HOSTS_FILE):
            if not (self.directory / name).is_file():
                raise ValueError(f'{what}: no {name} there (make the directory with '
                                 '`flexjoint certs DIR --hosts NAME=ADDRESS ...`)')
        try:
            doc = yaml.safe_load((self.directory / HOSTS_FILE).read_text(encoding='utf-8'))
            self.hosts = [parse_host(f'{h["name"]}={h["address"]}') for h in doc['hosts']]
            self.name = str(doc['this'])
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as error:
            raise ValueError(f'{what}: {HOSTS_FILE} is not one of `flexjoint certs`: '
                             f'{error}') from None
        names = [n for n, _ in self.hosts]
        if self.name not in names:
            raise ValueError(f'{what}: {HOSTS_FILE} names this host {self.name!r}, '
                             f'not one of its hosts {", ".join(names)}')
        self.index = names.index(self.name)
        self.address = self.hosts[self.index][1]
        # the key of the run's signed run_state and parameter_changes, one for all hosts
        try:
            self.run_key = (self.directory / RUN_KEY_FILE).read_text(encoding='ascii').strip()
        except OSError:
            raise ValueError(f'{what}: no {RUN_KEY_FILE} there (make the directory with '
                             '`flexjoint certs DIR --hosts NAME=ADDRESS ...`)') from None

    def file(self, name: str) -> Path:
        return (self.directory / name).resolve()

    def peers(self, domain_id: int, slot: int) -> list:
        """Return the (address, port) this participant connects to: those before it."""
        return [(address, participant_port(domain_id, s))
                for s in range(len(SLOTS)) for h, (_, address) in enumerate(self.hosts)
                if (s, h) < (slot, self.index)]

    def profile(self, domain_id: int, slot: int) -> str:
        """Return the Fast DDS profile of this host's participant of ``slot``."""
        return profile_xml(self.address, participant_port(domain_id, slot), slot,
                           self.peers(domain_id, slot), self.file(CA_FILE),
                           self.file(CERT_FILE), self.file(KEY_FILE))


def profile_xml(address: str, port: int, participant_id: int, peers, ca_file,
                cert_file, key_file) -> str:
    """
    Return a Fast DDS profile: TCPv4 with TLS only, on ``address``:``port``.

    ``peers``: (address, port) of the participants to connect to; their logical port is
    left to Fast DDS (the well-known ports of this participant's domain, participant
    ids 0 to len(SLOTS) - 1). Discovery timing as in config/fastdds_subnet.xml.
    """
    def locator(peer_address, peer_port):
        return (f'<locator><tcpv4><address>{escape(peer_address)}</address>'
                f'<physical_port>{int(peer_port)}</physical_port></tcpv4></locator>')

    peer_list = ''.join(locator(a, p) for a, p in peers)
    initial = (f'\n        <initialPeersList>{peer_list}</initialPeersList>'
               if peer_list else '')
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by `flexjoint run` for its certificates: flexjoint_ros/ros/tls.py says why -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>flexjoint_tls</transport_id>
      <type>TCPv4</type>
      <interfaceWhiteList><address>{escape(address)}</address></interfaceWhiteList>
      <listening_ports><port>{int(port)}</port></listening_ports>
      <maxInitialPeersRange>{len(SLOTS)}</maxInitialPeersRange>
      <tls>
        <verify_file>{escape(str(ca_file))}</verify_file>
        <cert_chain_file>{escape(str(cert_file))}</cert_chain_file>
        <private_key_file>{escape(str(key_file))}</private_key_file>
        <verify_mode><verify>VERIFY_PEER</verify></verify_mode>
        <options>
          <option>DEFAULT_WORKAROUNDS</option>
          <option>NO_COMPRESSION</option>
          <option>NO_SSLV2</option>
          <option>NO_SSLV3</option>
          <option>NO_TLSV1</option>
          <option>NO_TLSV1_1</option>
        </options>
      </tls>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="flexjoint_tls" is_default_profile="true">
    <rtps>
      <participantID>{int(participant_id)}</participantID>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>{initial}
      </builtin>
      <userTransports><transport_id>flexjoint_tls</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def openssl_conf_text() -> str:
    """
    Return the OpenSSL configuration that makes an accepting TLS side require a certificate.

    The bundled OpenSSL applies ``system_default`` to every SSL context it makes: Fast
    DDS's accepted links then ask for the peer's certificate and fail without one the
    CA signed (``Require``), which Fast DDS's own ``verify_mode`` does not do there.
    """
    return ('# written by flexjoint run --certs (flexjoint_ros/ros/tls.py says why)\n'
            'openssl_conf = flexjoint_openssl_init\n'
            '[flexjoint_openssl_init]\n'
            'ssl_conf = flexjoint_ssl\n'
            '[flexjoint_ssl]\n'
            'system_default = flexjoint_tls_default\n'
            '[flexjoint_tls_default]\n'
            'VerifyMode = Peer,Require\n'
            'MinProtocol = TLSv1.2\n')


def write_environment(host: TlsHost, domain_id: int, directory: Path):
    """
    Write every slot's profile and the OpenSSL file into ``directory``; return env_of.

    ``env_of(base_env, participant)`` returns ``base_env`` with that participant's
    profile (FASTRTPS_DEFAULT_PROFILES_FILE) and OPENSSL_CONF.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    conf = directory / 'openssl.cnf'
    conf.write_text(openssl_conf_text(), encoding='utf-8')
    paths = {}
    for name, slot in SLOTS.items():
        paths[name] = directory / f'fastdds_tls_{name}.xml'
        paths[name].write_text(host.profile(domain_id, slot), encoding='utf-8')

    def env_of(base_env: dict, participant: str) -> dict:
        env = dict(base_env)
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(paths[participant])
        env['OPENSSL_CONF'] = str(conf)
        return env
    return env_of


def refuse_split(nodes, discovery: str, certs, single_process: bool = False,
                 foxglove_port=None) -> None:
    """
    Raise ValueError for a split graph over the network without certificates, in one line.

    ``--nodes`` with ``--discovery subnet`` would put the lockstep itself on open UDP,
    where any participant on the network could read, retune and forge it.
    ``--certs`` is for a split graph, on its own transport.
    """
    if certs is None:
        if nodes and discovery == 'subnet':
            raise ValueError('--nodes with --discovery subnet: a graph split over the network '
                             'runs only over authenticated links; give --certs DIR/HOST '
                             '(made by `flexjoint certs`) instead of --discovery subnet')
        return
    if not nodes:
        raise ValueError('--certs is for a graph split over hosts: give --nodes too')
    if discovery != 'localhost':
        raise ValueError('--certs with --discovery subnet: with --certs the graph is on TLS '
                         'only, its peers the hosts of hosts.yaml; leave out --discovery')
    if single_process or foxglove_port is not None:
        raise ValueError('--certs with --single-process or --foxglove: not supported '
                         '(each process of a TLS run has its own port)')
