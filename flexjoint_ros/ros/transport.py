"""
The middleware environment of a graph run: by default loopback UDP only, on this machine.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` would confine discovery, but
rmw_fastrtps then installs its own transports, shared memory among them, and
ignores ``FASTDDS_BUILTIN_TRANSPORTS``; shared memory stalled loaded runs
(docs/decisions.md). So a run uses the Fast DDS profile
``config/fastdds_loopback.xml`` instead: one UDPv4 transport bound to 127.0.0.1,
unicast discovery to the local participant ports, no multicast. rmw_fastrtps
leaves a profile's transports alone under ``SUBNET``, the range set here; the
profile, not the range, keeps every packet on this machine.

``discovery='subnet'`` makes a process reachable from other hosts on purpose: the
gateway's network half (nodes/gateway.py; ``flexjoint run --discovery subnet`` keeps
the graph itself on loopback) and the parts of a split graph (``--nodes``). The
profile ``config/fastdds_subnet.xml`` (UDPv4 on every interface, multicast discovery
announced every 0.5 s after 10 initial announcements 0.1 s apart, static peers over 32
participant ids, still no shared memory) and ``ROS_STATIC_PEERS`` from ``peers``
(``--peer``), or the caller's own if none. The faster announcements are what lets the
far part of a split graph meet a plant that lives a few seconds (docs/results.md,
bench/split_discovery.py).
"""

import os
from pathlib import Path

from ..param_files import config_dir

PROFILE_NAME = 'fastdds_loopback.xml'
SUBNET_PROFILE_NAME = 'fastdds_subnet.xml'
DISCOVERY = ('localhost', 'subnet')
# Variables that would add peers or profiles beside ours (rmw adds the multicast
# group as a peer whenever static peers are set under SUBNET).
CLEARED = ('ROS_STATIC_PEERS', 'FASTDDS_BUILTIN_TRANSPORTS', 'RMW_FASTRTPS_USE_QOS_FROM_XML',
           'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_LOCALHOST_ONLY')


def profile_path(discovery: str = 'localhost') -> Path:
    """Return the installed (or source-tree) Fast DDS profile of a discovery range."""
    if discovery not in DISCOVERY:
        raise ValueError(f'discovery {discovery!r}: choose one of {", ".join(DISCOVERY)}')
    path = config_dir() / (PROFILE_NAME if discovery == 'localhost' else SUBNET_PROFILE_NAME)
    if not path.is_file():
        raise FileNotFoundError(f'Fast DDS profile {path} is missing: reinstall flexjoint_ros')
    return path


def graph_environment(base: dict = None, domain_id: int = None, discovery: str = 'localhost',
                      peers=()) -> dict:
    """
    Return ``base`` (default: this process's environment) set up for a graph run.

    A user's own Fast DDS profile or transport choice is replaced, on purpose:
    the run's determinism tests were made on this transport. ``peers`` (hosts,
    as ``ROS_STATIC_PEERS``) need ``discovery='subnet'``: confined to this
    machine, the graph could not answer them.
    """
    env = dict(os.environ if base is None else base)
    inherited_peers = env.get('ROS_STATIC_PEERS', '')
    path = profile_path(discovery)
    if peers and discovery != 'subnet':
        raise ValueError('--peer needs --discovery subnet: the default confines the graph '
                         'to this machine')
    for key in CLEARED:
        env.pop(key, None)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    if discovery == 'subnet':
        static = ';'.join(str(p) for p in peers) or inherited_peers
        if static:
            env['ROS_STATIC_PEERS'] = static
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    return env


def apply_to_this_process(env: dict) -> None:
    """Copy the graph's middleware settings into ``os.environ`` (before ``rclpy.init``)."""
    for key in CLEARED:
        os.environ.pop(key, None)
    # OPENSSL_CONF: a TLS run's (ros/tls.py), before the first TLS context of Fast DDS
    for key in ('RMW_IMPLEMENTATION', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_DOMAIN_ID', 'ROS_STATIC_PEERS',
                'OPENSSL_CONF'):
        if key in env:
            os.environ[key] = env[key]
