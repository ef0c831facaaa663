"""
Benchmark: a gateway run under a garbage flood and 30 extra subscribers on the network side.

Usage: ``bench/gateway_flood.py [PAIRS] [DURATION_S]`` (default 2 pairs, 0.5 s: 5001
steps), as root (network namespaces, as test/ros/test_two_hosts.py). The graph runs with
``--discovery subnet`` in namespace A (127.0.100.1), so only its gateway is on the
network; namespace B (127.0.100.2) holds the cell controller (test/cell_controller.py,
the README's subscriber) and, in the flooded run, a flooder that

- publishes 10,000 garbage messages/s on ``/process_force/wrench`` of the network domain
  (the issue's attack, which held an exposed graph at step 1 at 6,600/s), as raw bytes,
  and sends as many UDP datagrams/s with an RTPS header and garbage after it to the RTPS
  ports of participants 0-3 of that domain on A (the gateway's network half among them),
  as fast as its CPU allows up to that rate (it says the rate it reached);
- and, in a process of its own, holds 30 extra reliable subscribers of
  ``/estimated_wrench`` (the issue's 30, which made an exposed graph 9.3x slower),
  spinning (it says how many estimates each took).

Clean and flooded runs alternate (clean first in even pairs). Per run: the stepping wall
time (the plant's ``all nodes ready`` to ``finished`` log stamps), the whole command's,
the estimates the cell received, and the gateway's forwarded and dropped counts (its
last line). Last line: ``gateway_flood: R x`` (the median flooded / clean stepping time).
"""

import os
from pathlib import Path
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))

import cell_controller  # noqa: E402
from netns_helpers import ADDRESSES, cell_env, in_namespace, two_hosts  # noqa: E402

from flexjoint_ros.ros import transport  # noqa: E402
from flexjoint_ros.tools.domains import free_domain_id  # noqa: E402

FLOOD_RATE_HZ = 10_000
EXTRA_SUBSCRIBERS = 30
LOG_STAMP = re.compile(r'\[(\d+\.\d+)\] \[plant_simulator\]: (all nodes ready|finished)')


def network_env(domain: int) -> dict:
    """Return a cell PC's environment (netns_helpers.cell_env) that finds this package."""
    env = cell_env(domain)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    return env


def flooder(domain: int, rate_hz: int) -> None:
    """Flood the network domain from namespace B (``--flooder DOMAIN``) until SIGTERM."""
    import socket

    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('flooder')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST)
    garbage_pub = node.create_publisher(WrenchStamped, '/process_force/wrench', reliable)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    base = 7400 + 250 * domain
    # discovery (multicast port, sent unicast) and each participant's unicast ports
    ports = [base] + [base + 10 + 2 * p + k for p in range(4) for k in (0, 1)]
    header = b'RTPS' + bytes((2, 3, 1, 15)) + os.urandom(12)
    # garbage made once: the flood's rate is then the sends', not the random generator's
    payloads = [os.urandom(24) for _ in range(64)]
    datagrams = [header + os.urandom(40) for _ in range(64)]
    sent = 0
    started = time.monotonic()
    _say_on_sigterm(lambda elapsed: f'flooded {sent / elapsed:.0f} messages/s and as many '
                                    'datagrams/s')
    print('subscribed', flush=True)
    while True:
        due = int((time.monotonic() - started) * rate_hz)
        while sent < due:
            garbage_pub.publish(payloads[sent % 64])
            try:
                udp.sendto(datagrams[sent % 64], (ADDRESSES[0], ports[sent % len(ports)]))
            except OSError:
                pass
            sent += 1
        time.sleep(0.001)


def subscribers(count: int) -> None:
    """Hold ``count`` reliable subscribers of /estimated_wrench, spinning (``--subscribers``)."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('extra_subscribers')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    received = [0] * count

    def counter(i):
        def on_message(_):
            received[i] += 1
        return on_message
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST)
    for i in range(count):
        node.create_subscription(WrenchStamped, '/estimated_wrench', counter(i), reliable,
                                 raw=True)
    _say_on_sigterm(lambda _: f'{count} subscribers took {min(received)}-{max(received)}')
    print('subscribed', flush=True)
    while True:
        executor.spin_once(timeout_sec=0.05)


def _say_on_sigterm(line) -> None:
    """On SIGTERM print ``line(elapsed_s)`` and exit: the bench reads it."""
    started = time.monotonic()

    def say_and_go(*_):
        print(line(time.monotonic() - started), flush=True)
        os._exit(0)
    signal.signal(signal.SIGTERM, say_and_go)


def start_in(namespace: str, argv: list, env: dict) -> subprocess.Popen:
    proc = subprocess.Popen(in_namespace(namespace, argv), env=env, stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == 'subscribed'
    return proc


def one_run(hosts, work: Path, duration_s: float, flooded: bool) -> dict:
    lease = free_domain_id()
    steps = int(round(duration_s / 1e-4)) + 1
    procs = []
    try:
        if flooded:
            for role in ('--flooder', '--subscribers'):
                procs.append(start_in(hosts[1], [sys.executable, __file__, role,
                                                 str(lease.domain)], network_env(lease.domain)))
        cell = start_in(hosts[1], [sys.executable, cell_controller.SCRIPT, str(steps), '600'],
                        network_env(lease.domain))
        env = transport.graph_environment()
        env['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
        started = time.monotonic()
        run = subprocess.run(in_namespace(hosts[0], [
            sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(work / 'bag'),
            '--duration', str(duration_s), '--no-report', '--timeout', '600',
            '--domain-id', str(lease.domain), '--discovery', 'subnet',
            '--wait-subscribers', str(1 + EXTRA_SUBSCRIBERS * flooded)]),
            env=env, cwd=REPO, capture_output=True, text=True, timeout=900)
        whole_s = time.monotonic() - started
        out, _ = cell.communicate(timeout=120)
        got = cell_controller.report(out)
    finally:
        said = []
        for proc in procs:
            proc.terminate()
            try:
                said.append(proc.communicate(timeout=30)[0].strip())
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
        flood = '; '.join(said)
        lease.release()
    stamps = {kind: float(t) for t, kind in LOG_STAMP.findall(run.stderr)}
    gateway = re.search(r'gateway: /estimated_wrench (\d+) forwarded, (\d+) dropped',
                        run.stderr)
    return {'exit': run.returncode, 'whole_s': whole_s,
            'stepping_s': stamps.get('finished', float('nan'))
            - stamps.get('all nodes ready', float('nan')),
            'received': got['received'], 'steps': steps,
            'forwarded': int(gateway.group(1)) if gateway else -1,
            'dropped': int(gateway.group(2)) if gateway else -1,
            'flood': flood,
            'tail': '' if run.returncode == 0 else run.stderr[-400:].replace('\n', ' ')}


def main() -> int:
    if sys.argv[1:2] == ['--flooder']:
        flooder(int(sys.argv[2]), FLOOD_RATE_HZ)
    if sys.argv[1:2] == ['--subscribers']:
        subscribers(EXTRA_SUBSCRIBERS)
    pairs = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    duration_s = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
    times = {False: [], True: []}
    print('| run | exit | stepping s | whole s | estimates to the cell | gateway forwarded '
          '| dropped |')
    print('|---|---|---|---|---|---|---|')
    for i in range(pairs):
        for flooded in ((False, True) if i % 2 == 0 else (True, False)):
            with two_hosts() as hosts, tempfile.TemporaryDirectory() as tmp:
                r = one_run(hosts, Path(tmp), duration_s, flooded)
            times[flooded].append(r['stepping_s'])
            print(f"| {'flooded' if flooded else 'clean'} {i + 1} | {r['exit']} | "
                  f"{r['stepping_s']:.1f} | {r['whole_s']:.1f} | {r['received']} of "
                  f"{r['steps']} | {r['forwarded']} | {r['dropped']} |"
                  + (f" {r['flood']}" if r['flood'] else '')
                  + (f" {r['tail']}" if r['tail'] else ''), flush=True)
    ratio = statistics.median(times[True]) / statistics.median(times[False])
    print(f'gateway_flood: {ratio:.2f} x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
