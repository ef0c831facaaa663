"""
Benchmark: how often the far part of a split graph fails to see the run end.

Usage: ``bench/split_discovery.py [RUNS] [FAR_WAIT_S] [--peers]`` (default 10 runs,
20 s), as root (network namespaces); ``--peers``: each side gets ``--peer`` with the
other side's address (static unicast discovery beside multicast). Each run is the
split of ``test/ros/test_two_hosts.py``: two network namespaces joined by a veth pair
(127.0.100.1/24, 127.0.100.2/24), created afresh for each run as each test gets them;
plant and recorder in one (``--nodes plant_simulator,bag_recorder``), the other four
nodes in the other, ``--discovery subnet`` on one fixed domain, 0.05 s of sim time.
A run fails when the recorder's side does not exit 0 with a complete bag, or when the
far side has not ended by itself (exit 0) within FAR_WAIT_S after the recorder's side
(it is then stopped with SIGINT, as the test used to). Prints one line a run, then
``split_discovery_failures: P % (F of N runs)``.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))

from netns_helpers import ADDRESSES, in_namespace, two_hosts  # noqa: E402

from flexjoint_ros.bag import reader  # noqa: E402
from flexjoint_ros.ros import topics, transport  # noqa: E402
from flexjoint_ros.tools.domains import free_domain_id  # noqa: E402

DURATION_S = 0.05
N_STEPS = int(round(DURATION_S / 1e-4)) + 1


def run_in(namespace: str, bag: Path, domain: int, nodes: str, peer: str = None):
    env = transport.graph_environment()
    env['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    cmd = in_namespace(namespace, [
        sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
        '--duration', str(DURATION_S), '--no-report', '--timeout', '200',
        '--domain-id', str(domain), '--discovery', 'subnet', '--nodes', nodes,
        *(['--peer', peer] if peer else [])])
    return subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def complete(bag: Path) -> bool:
    try:
        opened = reader.open_bag(bag)
        return all(len(opened.raw_messages('/' + name).length) == N_STEPS
                   for name in topics.PER_STEP)
    except Exception:  # noqa: BLE001 - any unreadable bag is a failed run
        return False


def one_run(hosts, work: Path, far_wait_s: float, peers: bool) -> tuple:
    lease = free_domain_id()
    try:
        started = time.monotonic()
        near = run_in(hosts[0], work / 'split', lease.domain, 'plant_simulator,bag_recorder',
                      ADDRESSES[1] if peers else None)
        far = run_in(hosts[1], work / 'unused', lease.domain,
                     'encoder_quantizer,axis_controller,process_force,observer',
                     ADDRESSES[0] if peers else None)
        _, err_near = near.communicate(timeout=240)
        near_s = time.monotonic() - started
        try:
            _, err_far = far.communicate(timeout=far_wait_s)
        except subprocess.TimeoutExpired:
            far.send_signal(signal.SIGINT)
            _, err_far = far.communicate(timeout=30)
        far_s = time.monotonic() - started
        ok = near.returncode == 0 and far.returncode == 0 and complete(work / 'split')
        note = '' if ok else (err_near[-300:] + ' | ' + err_far[-300:]).replace('\n', ' ')
        return ok, near.returncode, far.returncode, near_s, far_s, note
    finally:
        lease.release()


def main() -> int:
    args = [a for a in sys.argv[1:] if a != '--peers']
    peers = '--peers' in sys.argv[1:]
    runs = int(args[0]) if args else 10
    far_wait_s = float(args[1]) if len(args) > 1 else 20.0
    failures = 0
    for i in range(runs):
        # fresh namespaces each run, as each test of test_two_hosts.py gets
        with two_hosts() as hosts, tempfile.TemporaryDirectory() as tmp:
            ok, code_near, code_far, near_s, far_s, note = one_run(hosts, Path(tmp),
                                                                   far_wait_s, peers)
        failures += not ok
        print(f'run {i + 1}: {"ok" if ok else "FAILED"}  recorder side exit {code_near} '
              f'after {near_s:.1f} s, far side exit {code_far} after {far_s:.1f} s'
              + (f'  {note}' if note else ''), flush=True)
    print(f'split_discovery_failures: {100.0 * failures / runs:.1f} % ({failures} of {runs} runs)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
