"""
Two "hosts" on this machine: network namespaces joined by a veth pair.

Only loopback-range addresses (127.0.100.1/24 and 127.0.100.2/24) are ever
assigned, with ``route_localnet`` so the kernel routes them on the veth; nothing
leaves the machine. Everything created is removed on exit, also on failure.
"""

import contextlib
import os
import shutil
import subprocess

import pytest

ADDRESSES = ('127.0.100.1', '127.0.100.2')
PREFIX = 24


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=20,
                          check=check)


def _forbidden() -> str:
    """Return why this machine cannot make namespaces ('' if it can)."""
    if shutil.which('ip') is None:
        return 'no `ip` command (iproute2)'
    if os.geteuid() != 0:
        return 'network namespaces need root'
    name = f'fjprobe{os.getpid()}'
    result = _ip('netns', 'add', name, check=False)
    if result.returncode:
        return f'`ip netns add` refused: {result.stderr.strip()}'
    _ip('netns', 'delete', name, check=False)
    return ''


@contextlib.contextmanager
def two_hosts():
    """Yield (namespace A, namespace B); A has 127.0.100.1, B 127.0.100.2; skip if forbidden."""
    reason = _forbidden()
    if reason:
        pytest.skip(f'this machine forbids network namespaces: {reason}')
    tag = f'{os.getpid() % 100000}'
    names = (f'fjA{tag}', f'fjB{tag}')
    links = (f'fjvA{tag}', f'fjvB{tag}')
    created = []
    try:
        for name in names:
            _ip('netns', 'add', name)
            created.append(name)
        _ip('link', 'add', links[0], 'type', 'veth', 'peer', 'name', links[1])
        for name, link, address in zip(names, links, ADDRESSES):
            _ip('link', 'set', link, 'netns', name)
            _ip('-n', name, 'link', 'set', 'lo', 'up')
            _ip('-n', name, 'addr', 'add', f'{address}/{PREFIX}', 'dev', link)
            _ip('-n', name, 'link', 'set', link, 'up')
            subprocess.run(['ip', 'netns', 'exec', name, 'sysctl', '-q', '-w',
                            f'net.ipv4.conf.{link}.route_localnet=1'], check=True,
                           timeout=20)
        yield names
    finally:
        # deleting a namespace deletes its end of the veth, and so the pair
        for name in created:
            _ip('netns', 'delete', name, check=False)


def cell_env(domain: int) -> dict:
    """Return a cell PC's environment: the domain, Fast DDS, no flexjoint settings."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_STATIC_PEERS',
                        'ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTDDS_BUILTIN_TRANSPORTS',
                        'ROS_LOCALHOST_ONLY')}
    env.update(ROS_DOMAIN_ID=str(domain), RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
    return env


def in_namespace(name: str, argv: list) -> list:
    """Return ``argv`` run inside namespace ``name``."""
    return ['ip', 'netns', 'exec', name, *argv]
