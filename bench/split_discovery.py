"""
Benchmark: how often the far part of a split graph fails to see the run end.

Usage: ``bench/split_discovery.py [RUNS] [FAR_WAIT_S] [--outsider]`` (default 10 runs,
20 s), as root (network namespaces); ``--outsider``: every second run has a participant
with another CA's certificate on the far host, trying every port of the graph
(test/tls_outsider.py), and the recorder side's wall times with and without it are
compared. Each run is the split of ``test/ros/test_two_hosts.py``: two network
namespaces joined by a veth pair (127.0.100.1/24, 127.0.100.2/24), created afresh for
each run as each test gets them; plant and recorder in one (``--nodes
plant_simulator,bag_recorder``), the other four nodes in the other, each with
``--certs`` of one run CA (TLS only: ``--discovery subnet`` with ``--nodes`` is refused
since issue 22) on one fixed domain, 0.05 s of sim time.
A run fails when the recorder's side does not exit 0 with a complete bag, or when the
far side has not ended by itself (exit 0) within FAR_WAIT_S after the recorder's side
(it is then stopped with SIGINT, as the test used to). Prints one line a run, then
``split_discovery_failures: P % (F of N runs)``.
"""

import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))

from netns_helpers import ADDRESSES, in_namespace, two_hosts  # noqa: E402
import tls_outsider  # noqa: E402

from flexjoint_ros.bag import reader  # noqa: E402
from flexjoint_ros.ros import tls, topics, transport  # noqa: E402
from flexjoint_ros.tools.certs import make_certs  # noqa: E402
from flexjoint_ros.tools.domains import free_domain_id  # noqa: E402

DURATION_S = 0.05
N_STEPS = int(round(DURATION_S / 1e-4)) + 1


def run_in(namespace: str, bag: Path, domain: int, nodes: str, certs: Path):
    env = transport.graph_environment()
    env['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    cmd = in_namespace(namespace, [
        sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
        '--duration', str(DURATION_S), '--no-report', '--timeout', '200',
        '--domain-id', str(domain), '--certs', str(certs), '--nodes', nodes])
    return subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def complete(bag: Path) -> bool:
    try:
        opened = reader.open_bag(bag)
        return all(len(opened.raw_messages('/' + name).length) == N_STEPS
                   for name in topics.PER_STEP)
    except Exception:  # noqa: BLE001 - any unreadable bag is a failed run
        return False


def start_outsider(namespace: str, work: Path, domain: int):
    """Start a participant with another CA's certificate on the far host (tls_outsider)."""
    make_certs(work / 'foreign', [f'x={ADDRESSES[1]}'], days=1)
    profile = work / 'foreign.xml'
    profile.write_text(tls_outsider.foreign_profile(tls.TlsHost(work / 'certs' / 'b'), domain,
                                                    work / 'foreign' / 'x'))
    env = {k: v for k, v in os.environ.items() if not k.startswith(('FASTRTPS', 'FASTDDS'))}
    env.update(ROS_DOMAIN_ID=str(domain), RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
               ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    proc = subprocess.Popen(in_namespace(namespace, [sys.executable, tls_outsider.SCRIPT,
                                                      'forge', '86400']), env=env,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'started'
    return proc


def one_run(hosts, work: Path, far_wait_s: float, outsider: bool) -> tuple:
    lease = free_domain_id()
    make_certs(work / 'certs', [f'a={ADDRESSES[0]}', f'b={ADDRESSES[1]}'], days=1)
    foreign = start_outsider(hosts[1], work, lease.domain) if outsider else None
    try:
        started = time.monotonic()
        near = run_in(hosts[0], work / 'split', lease.domain, 'plant_simulator,bag_recorder',
                      work / 'certs' / 'a')
        far = run_in(hosts[1], work / 'unused', lease.domain,
                     'encoder_quantizer,axis_controller,process_force,observer',
                     work / 'certs' / 'b')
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
        if foreign is not None:
            foreign.send_signal(signal.SIGINT)
            seen = tls_outsider.report(foreign.communicate(timeout=60)[0])
            ok = ok and not seen['seen'] and not seen['estimates']
            note += f' outsider saw {sorted(seen["seen"])}, {seen["estimates"]} estimates'
        return ok, near.returncode, far.returncode, near_s, far_s, note
    finally:
        if foreign is not None and foreign.poll() is None:
            foreign.kill()
        lease.release()


def main() -> int:
    args = [a for a in sys.argv[1:] if a != '--outsider']
    outsider = '--outsider' in sys.argv[1:]
    runs = int(args[0]) if args else 10
    far_wait_s = float(args[1]) if len(args) > 1 else 20.0
    failures = 0
    walls = {False: [], True: []}
    for i in range(runs):
        # fresh namespaces each run, as each test of test_two_hosts.py gets; with
        # --outsider alternating, so that both see the same machine load
        with_outsider = outsider and i % 2 == 1
        with two_hosts() as hosts, tempfile.TemporaryDirectory() as tmp:
            ok, code_near, code_far, near_s, far_s, note = one_run(hosts, Path(tmp),
                                                                   far_wait_s, with_outsider)
        walls[with_outsider].append(near_s)
        failures += not ok
        print(f'run {i + 1}: {"ok" if ok else "FAILED"}  recorder side exit {code_near} '
              f'after {near_s:.1f} s, far side exit {code_far} after {far_s:.1f} s'
              + (f'  {note}' if note else ''), flush=True)
    if walls[True]:
        print('recorder side wall, median: ' + ', '.join(
            f'{statistics.median(w):.1f} s {"with" if k else "without"} the outsider'
            for k, w in sorted(walls.items())) + ' ({:.2f} x)'.format(
                statistics.median(walls[True]) / statistics.median(walls[False])))
    print(f'split_discovery_failures: {100.0 * failures / runs:.1f} % ({failures} of {runs} runs)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
