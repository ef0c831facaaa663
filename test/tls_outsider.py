"""
A participant beside a TLS graph: it lists the nodes it discovers and forges process forces.

Run as ``python tls_outsider.py forge|watch LISTEN_S [WANT_NODE ...]`` with its own Fast
DDS profile in the environment (a TLS one: the graph has no UDP). It prints ``started``,
then, every spin, notes the node names it discovers and, with ``forge``, publishes a
forged ``/process_force/wrench`` (a plausible 50 N, a stamp of the lockstep's grid), until
LISTEN_S seconds have passed, it has seen every WANT_NODE, or SIGINT/SIGTERM. (A
participant that holds a host certificate is the graph: its forgeries reach the plant,
so the one that shows the vantage point works only watches.) Then one line, read by
:func:`report`::

    seen <name,name,...|-> estimates <count> forged <count>
"""

import sys
import time

SCRIPT = __file__


def report(out: str) -> dict:
    """Return {'seen': set of node names, 'estimates': int, 'forged': int}."""
    words = out.split()
    assert 'seen' in words, out
    i = words.index('seen')
    names = set() if words[i + 1] == '-' else set(words[i + 1].split(','))
    return {'seen': names, 'estimates': int(words[i + 3]), 'forged': int(words[i + 5])}


def foreign_profile(host, domain_id: int, foreign_dir) -> str:
    """
    Return the profile of an outsider on ``host`` (a tls.TlsHost): another CA's certificate.

    It trusts the run's CA (public) and tries every port of the graph on every host: the
    strongest outsider without the CA's key. ``foreign_dir``: a host directory of
    another ``flexjoint certs``. Its own port is the one after the graph's table.
    """
    from flexjoint_ros.ros import tls
    every_port = [(address, tls.participant_port(domain_id, slot))
                  for slot in range(len(tls.SLOTS)) for _, address in host.hosts]
    return tls.profile_xml(host.address, tls.participant_port(domain_id, len(tls.SLOTS)),
                           len(tls.SLOTS), every_port, host.file(tls.CA_FILE),
                           foreign_dir / tls.CERT_FILE, foreign_dir / tls.KEY_FILE)


def main(forging: bool, listen_s: float, want: set) -> None:
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('tls_outsider')
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    estimates = []
    node.create_subscription(WrenchStamped, '/estimated_wrench', estimates.append, qos)
    forge = node.create_publisher(WrenchStamped, '/process_force/wrench', qos)
    seen, forged = set(), 0
    print('started', flush=True)
    deadline = time.monotonic() + listen_s
    try:
        while rclpy.ok() and time.monotonic() < deadline and not (want and want <= seen):
            rclpy.spin_once(node, timeout_sec=0.05)
            seen |= {name for name, _ in node.get_node_names_and_namespaces()} - {node.get_name()}
            if forging:
                msg = WrenchStamped()
                msg.header.stamp.nanosec = (forged % 500) * 100_000
                msg.header.frame_id = 'tool0'
                msg.wrench.force.x = 50.0
                forge.publish(msg)
                forged += 1
    except (Exception, KeyboardInterrupt):  # noqa: BLE001 - SIGINT ends the listening
        pass
    print('seen', ','.join(sorted(seen)) or '-', 'estimates', len(estimates),
          'forged', forged, flush=True)


if __name__ == '__main__':
    if sys.argv[1] not in ('forge', 'watch'):
        raise SystemExit(f'tls_outsider.py: forge or watch, not {sys.argv[1]!r}')
    main(sys.argv[1] == 'forge', float(sys.argv[2]), set(sys.argv[3:]))
