"""DDS domain ids leased for one run: free RTPS ports here, and no other runner's lock."""

from pathlib import Path
import random
import tempfile

from .run_errors import RunError


def busy_udp_ports() -> set:
    """Local UDP ports bound on this machine (from /proc/net/udp and udp6)."""
    ports = set()
    for name in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            with open(name, encoding='ascii') as stream:
                next(stream)
                for line in stream:
                    ports.add(int(line.split()[1].rsplit(':', 1)[1], 16))
        except OSError:
            continue
    return ports


LOCK_DIR = Path(tempfile.gettempdir()) / 'flexjoint_ros_domains'


class DomainLease:
    """
    A DDS domain id held for one run through an advisory lock file.

    Free ports alone do not make a choice safe: two runners starting together
    see the same free ports. Each runner therefore holds an exclusive
    ``flock`` on ``<tmp>/flexjoint_ros_domains/<id>.lock`` for its whole run;
    the kernel drops it when the process ends, however it ends.
    """

    def __init__(self, domain: int, stream):
        self.domain = domain
        self._stream = stream

    @classmethod
    def try_acquire(cls, domain: int):
        import fcntl
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        stream = open(LOCK_DIR / f'{domain}.lock', 'a+')
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            stream.close()
            return None
        return cls(domain, stream)

    def release(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None


def free_domain_id(rng=random) -> DomainLease:
    """
    Lease a DDS domain id that no runner holds and whose RTPS ports are unbound here.

    The ports of domain d are 7400 + 250 d to 7400 + 250 d + 249 (RTPS defaults).
    """
    busy = busy_udp_ports()
    candidates = list(range(1, 200))
    rng.shuffle(candidates)
    for domain in candidates:
        base = 7400 + 250 * domain
        if any(base <= p < base + 250 for p in busy):
            continue
        lease = DomainLease.try_acquire(domain)
        if lease is not None:
            return lease
    raise RunError('no free DDS domain id between 1 and 199')
