"""
Benchmark: how long a participant joining across two network namespaces takes to be found.

Usage: ``bench/discovery_probe.py [TRIALS] [--peers]`` (default 6), as root. Each trial
makes fresh namespaces A and B (``test/netns_helpers.py``), all with the graph's
``--discovery subnet`` middleware (``ros/transport.py``): an early listener in B,
1.5 s later a talker in A, 0.5 s later a late listener in B. Each listener prints when
it first counts the talker's publisher of ``/chatter``. ``--peers``: static peers
(``ROS_STATIC_PEERS``) of the other side on both. Prints one line a trial, then
``discovery_probe_late_joiner_max: T s`` (the late listener's worst time to find the
talker; with Fast DDS's 3 s announcement period a lost first exchange shows as 2-3 s).
"""

from pathlib import Path
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))

from netns_helpers import ADDRESSES, in_namespace, two_hosts  # noqa: E402

from flexjoint_ros.ros import transport  # noqa: E402
from flexjoint_ros.tools.domains import free_domain_id  # noqa: E402

PROBE = """
import sys, time, rclpy
from std_msgs.msg import String
role, secs = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node(role)
if role == 'talker':
    pub = node.create_publisher(String, 'chatter', 10)
    end = time.monotonic() + secs
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    sys.exit(0)
t0, seen = time.monotonic(), None
while time.monotonic() - t0 < secs and seen is None:
    rclpy.spin_once(node, timeout_sec=0.1)
    if node.count_publishers('/chatter'):
        seen = time.monotonic() - t0
print(f'{seen:.2f}' if seen is not None else 'never', flush=True)
"""


def start(namespace: str, role: str, env: dict, secs: float):
    return subprocess.Popen(in_namespace(namespace, [sys.executable, '-c', PROBE, role,
                                                     str(secs)]),
                            env=env, stdout=subprocess.PIPE, text=True)


def main() -> int:
    args = [a for a in sys.argv[1:] if a != '--peers']
    peers = '--peers' in sys.argv[1:]
    trials = int(args[0]) if args else 6
    worst = 0.0
    for i in range(trials):
        lease = free_domain_id()
        try:
            with two_hosts() as (a, b):
                env_a, env_b = (transport.graph_environment(
                    domain_id=lease.domain, discovery='subnet',
                    peers=(other,) if peers else ()) for other in (ADDRESSES[1], ADDRESSES[0]))
                early = start(b, 'early', env_b, 12.0)
                time.sleep(1.5)
                talker = start(a, 'talker', env_a, 14.0)
                time.sleep(0.5)
                late = start(b, 'late', env_b, 12.0)
                seen = [p.communicate()[0].strip() for p in (early, late)]
                talker.kill()
                talker.wait()
        finally:
            lease.release()
        late_s = float(seen[1]) if seen[1] != 'never' else 12.0
        worst = max(worst, late_s)
        print(f'trial {i + 1}: early listener found the talker after {seen[0]} s of its own '
              f'(the talker started at 1.5 s), late listener after {seen[1]} s', flush=True)
    print(f'discovery_probe_late_joiner_max: {worst:.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
