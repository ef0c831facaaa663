"""
``flexjoint run``: the whole graph, one process per node (or one process), recorded.

Starts every node with its YAML files, waits for discovery (the plant's start
condition), shows progress on stderr, tears everything down (SIGINT, then
SIGKILL after a grace period), and leaves a bag and the results table. The nodes
and the runner use UDP only (ros/transport.py: no shared memory), so a killed
node leaves no /dev/shm file behind. Each run gets a free DDS domain with
discovery confined to this machine, so two runs never see each other.
"""

import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import yaml

from .. import __version__
from ..core.timebase import ns_to_s
from ..param_files import (
    NODE_NAMES,
    node_parameters,
    node_section,
    parameter_files,
    VISUALIZER,
)
from ..ros import topics, transport
from .preflight import check_run, NodeRefusedError, RefusedRunError

GRACE_S = 5.0
PROGRESS_PERIOD_S = 2.0
RECORDER = 'bag_recorder'
PLANT = 'plant_simulator'
# the recorder's drain timeout (10 s) and a margin for closing a large bag
RECORDER_AFTER_PLANT_S = 30.0
# the runner's reader of run_state: depth (transient-local and reliable, as its writers)
RUN_STATE_DEPTH = 100
# the visualizer's niceness: on 2 cores it takes the CPU the lockstep leaves
VISUALIZER_NICENESS = 10
# --rate R is held while the sim time reaches this fraction of R x the wall time
HELD_FRACTION = 0.95


class RunError(RuntimeError):
    """A run that failed; the message names the node or topic at fault."""

    exit_status = 1


class RunInterruptedError(RunError):
    """A run stopped by SIGINT or SIGTERM: exit status 128 + the signal (130 for Ctrl-C)."""

    def __init__(self, signum: int):
        self.signum = signum
        self.exit_status = 128 + signum
        super().__init__(f'interrupted by {signal.Signals(signum).name}')


def exit_status_text(code: int) -> str:
    """Describe a Popen exit status: 'exited with status 3', 'was killed by SIGKILL' (-9)."""
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'was killed by signal {-code}'
    return f'exited with status {code}'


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


def recorded_topics(process_model: str = 'milling', visualizer: bool = False) -> list:
    """Return the recorder's ``topics``: relative names, resolved in its own namespace."""
    # a weld also records its measured axial force (docs/interfaces.md)
    extra = topics.FSW_RECORDED if process_model == 'fsw' else ()
    if visualizer:
        extra += topics.VISUALIZATION_RECORDED
    return [f'{name}:{msgtype}' for name, msgtype in topics.RECORDED + extra]


def build_run(scenario_file, bag_path: Path, duration_s, wait_subscribers: int,
              rate: float = None, wait_timeout_s: float = None,
              correction: str = None, observer_params: dict = None,
              namespace: str = topics.ROOT, visualizer: bool = False,
              robots=(None, None)) -> tuple:
    """
    Write the runner's parameter overrides; return (overrides file, run_info YAML).

    ``visualizer``: the visualizer runs here. The plant then waits for its ready flag
    (its publishers matched by the recorder), the recorder records its two topics, and
    the observer counts it among the graph's own subscribers of estimated_wrench, so
    that ``--wait-subscribers`` still waits for external ones.

    The sections are ``/**/<node>``: they reach the node in any namespace (a bare
    ``<node>:`` reaches only ``/<node>``). run_info records the ``namespace``, which
    the bag tools strip from the bag's topic names (tools/bagdata.py), and, with
    ``robots`` (model file, true-robot file), both robots under ``robots``.
    """
    overrides = {}
    if correction is not None:
        overrides['axis_controller'] = {'correction.mode': str(correction)}
    plant = {'run_info_yaml': ''}
    if duration_s:
        plant['scenario.duration_s'] = float(duration_s)
    if rate:
        plant['real_time_factor'] = float(rate)
    if wait_timeout_s:
        plant['start_timeout_s'] = float(wait_timeout_s)
    overrides['plant_simulator'] = plant
    if visualizer:
        from ..nodes.plant_simulator import DEFAULT_NODES
        plant['wait_for_nodes'] = list(DEFAULT_NODES) + [VISUALIZER]
        # the recorder, on each of the visualizer's topics
        overrides[VISUALIZER] = {'expected_subscribers': [
            f'{name}=1' for name, _ in topics.VISUALIZATION_RECORDED]}
    overrides['observer'] = {'expected_subscribers': [
        f'{topics.OBSERVER_JOINT_STATES}={1 + int(visualizer)}',
        f'{topics.ESTIMATED_WRENCH}={2 + int(visualizer) + int(wait_subscribers)}']}
    overrides['observer'].update(observer_params or {})
    tmp = Path(tempfile.mkdtemp(prefix='flexjoint_run_'))
    path = tmp / 'runner.yaml'

    def write():
        doc = {node_section(node): {'ros__parameters': values}
               for node, values in overrides.items()}
        path.write_text(yaml.safe_dump(doc), encoding='utf-8')

    write()
    params = node_parameters(scenario_file, [path], robots)
    if params['axis_controller'].get('correction.mode', 'none') != 'none':
        # the axis controller cannot see the observer's and the encoder's parameters: the
        # correction is told what its estimate is made from (core/correction.refusal)
        overrides.setdefault('axis_controller', {}).update({
            'correction.estimator': params['observer'].get('observer.method', 'hgo'),
            'correction.speed_source': params['encoder_quantizer'].get('speed_source',
                                                                      'exact')})
        write()
        params = node_parameters(scenario_file, [path], robots)
    for node in params.values():
        node.pop('run_info_yaml', None)
    info = {
        'scenario': params['plant_simulator'].get('scenario.name', 'scenario'),
        'scenario_file': str(scenario_file or 'config/scenario_paper.yaml'),
        'namespace': topics.namespace(namespace),
        'package_version': __version__,
        'node_parameters': params,
        'correction': correction_note(params['axis_controller'].get('correction.mode', 'none')),
    }
    if any(robots or ()):
        # only then: a run on robot.yaml alone keeps today's run_info, bit for bit
        info['robots'] = robots_note(params, robots)
    info = yaml.safe_dump(info, sort_keys=True)
    plant['run_info_yaml'] = info
    overrides[RECORDER] = {
        'bag_path': str(bag_path),
        'topics': recorded_topics(params['process_force'].get('process_model', 'milling'),
                                  visualizer),
        'clock_every_n_steps': int(params[PLANT].get('clock_every_n_steps', 10)),
        'custom_data_yaml': yaml.safe_dump({'flexjoint_ros.run_info': info,
                                            'flexjoint_ros.version': __version__})}
    write()
    return path, info


def robots_note(params: dict, robots) -> dict:
    """
    Return run_info's ``robots``: the model's and the plant's file and robot.* values.

    The model is what the axis controller reads, the plant what the plant node reads
    (node_parameters holds each node's too; this says it at a glance).
    """
    model_file, true_file = robots
    note = {}
    for key, node, path in (('model', 'axis_controller', model_file),
                            ('plant', PLANT, true_file or model_file)):
        values = params[node]
        note[key] = {'file': str(path) if path else 'config/robot.yaml',
                     'robot': {k[len('robot.'):]: v for k, v in values.items()
                               if k.startswith('robot.')}}
    return note


def correction_note(mode: str) -> dict:
    """Return the run's tool-path correction as run_info states it (``truth`` as a bound)."""
    note = {'mode': mode}
    if mode == 'truth':
        note['upper_bound'] = ('corrected from the true process force, which a real cell does '
                               'not have: a bound to measure the estimate against')
    return note


def node_arguments(node: str, scenario_file, overrides_file: Path,
                   namespace: str = topics.ROOT, robots=(None, None)) -> list:
    """Return a node's ROS arguments: its parameter files in order, and its namespace."""
    args = ['--ros-args']
    for path in parameter_files(node, scenario_file, [overrides_file], robots):
        args += ['--params-file', str(path)]
    if topics.namespace(namespace) != topics.ROOT:
        args += ['-r', f'__ns:={topics.namespace(namespace)}']
    # No use_sim_time: every node takes its time from the stamps of the messages it
    # answers, never from /clock (docs/decisions.md).
    return args


class Progress:
    """A small rclpy node of the runner: /clock and run_state, for progress and faults."""

    def __init__(self, context, namespace: str = topics.ROOT):
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from ..ros.convert import stamp_to_ns
        self._stamp_to_ns = stamp_to_ns
        # in the run's namespace: its relative topics are this robot's, not another's
        self.node = rclpy.create_node('flexjoint_runner', context=context,
                                      namespace=topics.namespace(namespace))
        self.namespace = topics.namespace(namespace)
        self.sim_ns = 0
        self.state = {}
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, QoSProfile(depth=10))
        # deep, not the writers' depth 1: run_state has several writers (the plant, a node
        # that fails) and one instance, so a reader of depth 1 lets a later sample replace
        # a failed one before its callback ran, and the cause of the failure was lost
        self.node.create_subscription(
            String, topics.RUN_STATE, self._on_state,
            QoSProfile(depth=RUN_STATE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST))
        self.started = time.monotonic()
        self.last_print = 0.0
        self.last_sim_ns = 0
        self.last_time = self.started

    def _on_clock(self, msg) -> None:
        # Progress only, but /clock is open to anyone in the domain: take a value that is
        # a step, not behind, and at most 1 s of sim time ahead (a foreign 2e9 s is not)
        value = self._stamp_to_ns(msg.clock)
        steps = self.state.get('steps')
        if value % 100_000 == 0 and self.sim_ns <= value <= self.sim_ns + 1_000_000_000 \
                and (not steps or value <= steps * 100_000):
            self.sim_ns = value

    def _on_state(self, msg) -> None:
        state = yaml.safe_load(msg.data) or {}
        if self.state.get('state') == 'failed':
            return      # the first failure names the cause; what follows is its echo
        self.state = state

    def report(self, force: bool = False, dt_ns: int = 100_000) -> None:
        now = time.monotonic()
        if not force and now - self.last_print < PROGRESS_PERIOD_S:
            return
        rate = (self.sim_ns - self.last_sim_ns) / dt_ns / max(now - self.last_time, 1e-9)
        total = self.state.get('steps')
        done = self.sim_ns // dt_ns
        pct = f' ({100.0 * done / total:5.1f} %)' if total else ''
        print(f'  sim t {ns_to_s(self.sim_ns):7.3f} s  step {done}{pct}  {rate:7.0f} steps/s  '
              f'wall {now - self.started:6.1f} s', file=sys.stderr, flush=True)
        self.last_print, self.last_sim_ns, self.last_time = now, self.sim_ns, now


def _visualizer_start() -> None:
    """Start the visualizer below the lockstep's priority: it may lag, they must not."""
    _die_with_parent()
    os.nice(VISUALIZER_NICENESS)


def _die_with_parent() -> None:
    """In a child, before exec: get SIGTERM when the runner dies, however it dies."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _reason(progress) -> str:
    reason = progress.state.get('reason', '')
    return f' ({reason})' if reason else ''


def terminate_children(procs: dict) -> list:
    """SIGINT every live child, SIGKILL what is left after the grace period; return killed."""
    for proc in procs.values():
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + GRACE_S
    killed = []
    for name, proc in procs.items():
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
            killed.append(name)
    return killed


def run_graph(scenario_file=None, bag_path: Path = None, duration_s=None,
              single_process: bool = False, domain_id: int = None,
              wait_subscribers: int = 0, timeout_s: float = None,
              discovery: str = 'localhost', peers=(), nodes=None, rate: float = None,
              wait_timeout_s: float = None, correction: str = None,
              observer_params: dict = None, namespace: str = topics.ROOT,
              visualizer: bool = True, foxglove_port: int = None,
              robots=(None, None)) -> Path:
    """
    Run the graph and return the bag directory; RunError names what failed.

    ``discovery`` 'subnet' and ``peers`` make the graph reachable from other hosts
    (ros/transport.py); ``nodes`` starts only those nodes (the rest run elsewhere, on
    the same fixed ``domain_id``); ``rate`` paces the run to R x real time;
    ``wait_timeout_s`` bounds the wait for discovery and ``wait_subscribers``;
    ``correction`` sets the axis controller's tool-path correction mode;
    ``observer_params`` ({'observer.method': 'kalman', ..}) the observer's parameters;
    ``namespace`` moves every topic of the graph (``-r __ns:=`` for each node, the
    runner's own node, the recorder's topics), so that robots in other namespaces
    share the domain. ``visualizer`` False leaves the visualizer out (``--no-visualizer``);
    with ``nodes`` given it runs where ``nodes`` names it. ``foxglove_port`` serves the
    run to the Foxglove app on that port (tools/live_view.py): on 127.0.0.1, or on every
    interface with ``discovery`` 'subnet'.
    ``robots`` (model file, true-robot file) give every node the model and the plant
    and process nodes the true robot after it (robot_file.py).
    """
    namespace = topics.namespace(namespace)
    split = bool(nodes)
    nodes = [n for n in check_nodes(nodes) if visualizer or n != VISUALIZER]
    live_args = (None if foxglove_port is None
                 else live_view_arguments(foxglove_port, discovery, namespace))
    if rate is not None and not rate > 0.0:
        raise ValueError(f'--rate must be > 0, got {rate}')
    overrides_file, _ = build_run(scenario_file, bag_path, duration_s, wait_subscribers,
                                  rate, wait_timeout_s, correction, observer_params,
                                  namespace, VISUALIZER in nodes, robots)
    if domain_id is None:
        lease = free_domain_id()
    else:
        # a fixed id is the user's choice; hold its lock if we can, so runners avoid it
        lease = DomainLease.try_acquire(domain_id) or DomainLease(domain_id, None)
    # loopback UDP only, discovery on this machine (ros/transport.py says why)
    env = transport.graph_environment(domain_id=lease.domain, discovery=discovery,
                                      peers=peers)
    # this process's own rclpy node (progress) joins the same domain
    transport.apply_to_this_process(env)
    if discovery != 'localhost' or split:
        print(f'flexjoint run: discovery {discovery}'
              + (f', static peers {env["ROS_STATIC_PEERS"]}' if env.get('ROS_STATIC_PEERS')
                 else '') + f'; nodes here: {", ".join(nodes)}', file=sys.stderr)
    waits = WaitReport(wait_subscribers, (RECORDER in nodes) + ('axis_controller' in nodes)
                       + (VISUALIZER in nodes), namespace)

    def arguments(node: str) -> list:
        return node_arguments(node, scenario_file, overrides_file, namespace, robots)


    try:
        # before any process, in a domain of its own: a refusal is the only line printed
        scratch = free_domain_id()
        try:
            check_run(arguments, bag_path, scratch.domain)
        finally:
            scratch.release()
        print(f'flexjoint run: ROS_DOMAIN_ID={lease.domain}'
              + (f', namespace {namespace}' if namespace != topics.ROOT else '')
              + f', bag {bag_path}', file=sys.stderr)
        if single_process:
            _run_single_process(arguments, env, timeout_s, namespace, nodes, live_args)
        else:
            _run_processes(arguments, env, timeout_s, nodes, waits, rate, namespace, live_args)
    except NodeRefusedError as error:
        discard_unstarted_bag(bag_path, error)
        raise
    except RunError as error:
        if waits.gave_up(error):
            # nothing was run: a bag of no steps would only be mistaken for a run
            shutil.rmtree(bag_path, ignore_errors=True)
            raise RunError(f'{error}; {waits.describe()}; no bag written') from None
        missing = _incomplete_bag(bag_path)
        if not isinstance(error, RunInterruptedError):
            # the cause a failing node put on run_state, as the recorder kept it, where
            # this process's own reader had not taken it before the node's exit
            cause = '' if str(error).endswith(')') else _recorded_cause(bag_path)
            if missing or cause:
                raise RunError(f'{error}{cause}{missing}') from None
        raise
    finally:
        lease.release()
        # the overrides file is read by the nodes at start only; nothing needs it now
        shutil.rmtree(overrides_file.parent, ignore_errors=True)
    return bag_path


def live_view_arguments(port: int, discovery: str, namespace: str) -> list:
    """Return the ROS arguments of the Foxglove live view: its port, host and namespace."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f'--foxglove: a TCP port 0-65535, got {port!r}')
    host = '0.0.0.0' if discovery == 'subnet' else '127.0.0.1'
    args = ['--ros-args', '-p', f'port:={port}', '-p', f'host:={host}']
    if topics.namespace(namespace) != topics.ROOT:
        args += ['-r', f'__ns:={topics.namespace(namespace)}']
    return args


def _recorded_cause(bag_path: Path) -> str:
    """Return ' (reason)' of the bag's first failed run_state ('' if none or no bag)."""
    try:
        from ..bag.reader import read_strings
        from .bagdata import topic_of
        for _, text in read_strings(bag_path, topic_of(bag_path, topics.RUN_STATE)):
            state = yaml.safe_load(text) or {}
            if state.get('state') == 'failed' and state.get('reason'):
                return f' ({state["reason"]})'
    except Exception:  # noqa: BLE001 - no bag, or none closed: nothing to add
        pass
    return ''


def _incomplete_bag(bag_path: Path) -> str:
    """Name what a closed bag lacks, from the recorder's run summary ('' if nothing)."""
    try:
        from ..bag.reader import custom_data
        summary = yaml.safe_load(custom_data(bag_path).get('flexjoint_ros.run_summary', ''))
        missing = summary.get('missing') or {}
    except Exception:  # noqa: BLE001 - no bag, or none closed: nothing to add
        return ''
    return ''.join(f'; bag incomplete: {name} has {m["recorded"]} of {m["expected"]} samples'
                   for name, m in missing.items())


def refuse_if_unstarted(failure, progress, codes: dict) -> None:
    """
    Raise NodeRefusedError if a node refused its parameters (status 2) before step 0.

    A node exits 2 only for a bad parameter at start; the plant then never
    announced ``running``, so the bag holds nothing of the run. A recorder that
    refused (its bag path, say) created no bag: nothing may be removed then.
    """
    refused = [n for n, c in codes.items() if c == 2]
    if failure and refused and not progress.state:
        raise NodeRefusedError(
            f'node {refused[0]} refused its parameters at start (exit status 2)',
            bag_created=codes.get(RECORDER) != 2)


def discard_unstarted_bag(bag_path: Path, error: NodeRefusedError) -> None:
    """Remove the bag directory of a run refused before step 0: empty, it blocks a re-run."""
    import shutil
    if error.bag_created and bag_path is not None and Path(bag_path).is_dir():
        shutil.rmtree(bag_path, ignore_errors=True)
        print(f'flexjoint run: removed the empty bag {bag_path}', file=sys.stderr)


def _watch(executor, progress, timeout_s, exit_codes, waits=None, rate=None,
           stop=None) -> str:
    """
    Spin the runner's node until the run ends; return the failure, or None.

    ``exit_codes()`` maps each node to its exit status (None while it runs).
    RunInterruptedError once ``stop`` (a ros.spin.StopSignals) has a signal.
    The recorder ends by itself with status 0 only once run_state said
    finished and every topic drained (after failed: status 1), so its exit is
    the verdict; the runner's own view of run_state serves progress and reasons.
    """
    from ..ros.spin import spin_for

    started = time.monotonic()
    failure = None
    plant_left = None
    pace = RateWatch(rate)
    while executor.context.ok():
        spin_for(executor)
        if stop is not None and stop.signum is not None:
            raise RunInterruptedError(stop.signum)
        progress.report()
        if waits is not None:
            waits.report(progress)
        pace.check(progress)
        codes = exit_codes()
        dead = [n for n, c in codes.items() if c not in (None, 0)]
        if dead:
            # take what is already delivered (a node acknowledges its failed run_state
            # before it exits) before naming the cause
            spin_for(executor)
            failure = f'node {dead[0]} {exit_status_text(codes[dead[0]])}' + _reason(progress)
            break
        if RECORDER not in codes:
            # part of a graph: done when the run ended and its recorder, elsewhere, left
            done, failure = _remote_end(progress, codes)
            if done:
                break
            if timeout_s and time.monotonic() - started > timeout_s:
                failure = f'run did not finish within {timeout_s:g} s'
                break
            continue
        if codes[RECORDER] == 0:
            break
        if PLANT not in codes:
            continue
        # The plant leaves once its readers hold every sample; a recorder that then
        # still waits would wait for ever (it never heard the end of the run).
        if codes[PLANT] == 0 and plant_left is None:
            plant_left = time.monotonic()
        if plant_left is not None and time.monotonic() - plant_left > RECORDER_AFTER_PLANT_S:
            failure = (f'{RECORDER} did not finish within {RECORDER_AFTER_PLANT_S:g} s of '
                       f'{PLANT} exiting' + _reason(progress))
            break
        if timeout_s and time.monotonic() - started > timeout_s:
            failure = f'run did not finish within {timeout_s:g} s'
            break
    if waits is not None and failure is None:
        waits.ran()
    progress.report(force=True)
    return failure


def _run_processes(arguments, env, timeout_s, nodes=NODE_NAMES, waits=None, rate=None,
                   namespace: str = topics.ROOT, live_args=None) -> None:
    """
    Start each node of ``nodes`` as a process with ``arguments(node)``; watch the run.

    ``live_args``: the ROS arguments of the Foxglove live view, started beside the graph.
    """
    import rclpy
    from rclpy.context import Context

    from ..ros.spin import make_executor, StopSignals

    procs = {}
    # a SIGTERM to the runner tears the graph down like Ctrl-C: no orphans
    stop = StopSignals()
    order = [n for n in [RECORDER] + [n for n in NODE_NAMES if n != RECORDER] if n in nodes]
    context = Context()
    # the CLI's own arguments (`-p method:=kalman`) are not ROS arguments of this process
    rclpy.init(context=context, args=[])
    progress = Progress(context, namespace)
    executor = make_executor(context)
    executor.add_node(progress.node)
    failure = None
    try:
        for node in order:
            cmd = [sys.executable, '-m', f'flexjoint_ros.nodes.{node}', *arguments(node)]
            procs[node] = subprocess.Popen(
                cmd, env=env, start_new_session=True,
                preexec_fn=_visualizer_start if node == VISUALIZER else _die_with_parent)
        if live_args is not None:
            from .live_view import NODE_NAME as LIVE_VIEW
            procs[LIVE_VIEW] = subprocess.Popen(
                [sys.executable, '-m', 'flexjoint_ros.tools.live_view', *live_args], env=env,
                start_new_session=True, preexec_fn=_visualizer_start)
        failure = _watch(executor, progress, timeout_s,
                         lambda: {n: p.poll() for n, p in procs.items()}, waits, rate, stop)
    except KeyboardInterrupt:
        failure = RunInterruptedError(signal.SIGINT)
    except RunInterruptedError as interrupted:
        failure = interrupted
    finally:
        killed = terminate_children(procs)
        stop.restore()
        executor.shutdown()
        progress.node.destroy_node()
        rclpy.try_shutdown(context=context)
        if killed:
            print(f'flexjoint run: killed {", ".join(killed)} after {GRACE_S:g} s',
                  file=sys.stderr)
    refuse_if_unstarted(failure, progress, {n: p.returncode for n, p in procs.items()})
    if failure:
        raise failure if isinstance(failure, RunError) else RunError(failure)


def _run_single_process(arguments, env, timeout_s, namespace: str = topics.ROOT,
                        names=NODE_NAMES, live_args=None) -> None:
    """Run the node classes in one process on one executor, talking only through topics."""
    import importlib

    import rclpy
    from rclpy.context import Context

    from ..ros.parameter_check import refuse_unknown_parameters
    from ..ros.parameters import ParameterError
    from ..ros.spin import make_executor, StopSignals

    context = Context()
    rclpy.init(context=context, args=[])     # the CLI's arguments are not ROS arguments
    stop = StopSignals()
    nodes = {}
    failure = None
    executor = make_executor(context)
    progress = Progress(context, namespace)
    executor.add_node(progress.node)
    try:
        for name in names:
            module = importlib.import_module(f'flexjoint_ros.nodes.{name}')
            cls = next(c for c in vars(module).values()
                       if isinstance(c, type) and getattr(c, 'NODE_NAME', None) == name)
            nodes[name] = cls(context=context, use_global_arguments=False,
                              cli_args=arguments(name))
            refuse_unknown_parameters(nodes[name], arguments(name))
            executor.add_node(nodes[name])
        if live_args is not None:
            from .live_view import FoxgloveViewNode, NODE_NAME as LIVE_VIEW
            name = LIVE_VIEW
            nodes[name] = FoxgloveViewNode(context=context, use_global_arguments=False,
                                           cli_args=live_args)
            executor.add_node(nodes[name])
        failure = _watch(executor, progress, timeout_s,
                         lambda: {n: getattr(node, 'exit_code', None)
                                  for n, node in nodes.items()}, stop=stop)
    except ParameterError as error:
        raise RefusedRunError(f'{name}: {error}') from None
    except KeyboardInterrupt:
        failure = RunInterruptedError(signal.SIGINT)
    except RunInterruptedError as interrupted:
        failure = interrupted
    finally:
        stop.restore()
        for node in nodes.values():
            close = getattr(node, 'close', None)
            if close is not None:
                close()
        executor.shutdown()
        for node in list(nodes.values()) + [progress.node]:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    if failure:
        raise failure if isinstance(failure, RunError) else RunError(failure)


def check_nodes(nodes) -> list:
    """Return the nodes to start here (default all), in NODE_NAMES order; ValueError if bad."""
    if not nodes:
        return list(NODE_NAMES)
    unknown = sorted(set(nodes) - set(NODE_NAMES))
    if unknown:
        raise ValueError(f'--nodes: unknown {", ".join(unknown)}; the graph\'s nodes are '
                         + ', '.join(NODE_NAMES))
    return [n for n in NODE_NAMES if n in nodes]


def _remote_end(progress, codes) -> tuple:
    """
    Return (done, failure) of a run whose plant and recorder run elsewhere.

    Done once the plant's and the recorder's endpoints, seen before, have both left
    the graph (until then the recorder may still be repairing samples of our
    writers), judged from discovery rather than from run_state, which this
    process's reader may not get across hosts; a failed run_state ends it at once.
    Once run_state said finished, the wait for them to leave is bounded by
    RECORDER_AFTER_PLANT_S: by then the recorder has drained (drain_timeout_s, 10 s)
    or failed, so our writers' samples no longer matter; a lost goodbye of theirs
    cannot hold this part for ever. While it waits it says what it still sees.
    """
    node = progress.node
    # by the plant's own writer and the two nodes' names: the axis controller here reads
    # process_force/wrench too, so its readers do not tell whether the plant is there.
    # Names with their namespace: another robot's plant on the domain is not ours.
    ns = progress.namespace if hasattr(progress, 'namespace') else topics.ROOT
    names = {name for name, node_ns in node.get_node_names_and_namespaces() if node_ns == ns}
    writer = node.count_publishers(topics.resolve(ns, topics.PLANT_MOTOR_STATES)) > 0
    seen = ([f'the writer of {topics.resolve(ns, topics.PLANT_MOTOR_STATES)}'] if writer
            else []) + [f'node {n}' for n in (PLANT, RECORDER) if n in names]
    progress.remote_seen = getattr(progress, 'remote_seen', False) or bool(seen)
    state = progress.state.get('state')
    if state == 'failed':
        return True, f'{PLANT} failed' + _reason(progress)
    now = time.monotonic()
    if state == 'finished' and getattr(progress, 'finished_at', None) is None:
        progress.finished_at = now
    finished_at = getattr(progress, 'finished_at', None)
    if seen and finished_at is not None:
        if now - finished_at > RECORDER_AFTER_PLANT_S:
            print(f'flexjoint run: the run finished {RECORDER_AFTER_PLANT_S:g} s ago and '
                  f'discovery still shows {", ".join(seen)}: stopping the nodes here',
                  file=sys.stderr)
            return True, None
        if now - getattr(progress, 'said_waiting', 0.0) > 5.0:
            progress.said_waiting = now
            print(f'flexjoint run: run finished; waiting for {PLANT} and {RECORDER} to leave '
                  f'the graph (still seen: {", ".join(seen)})', file=sys.stderr, flush=True)
    if seen or not progress.remote_seen:
        return False, None
    print(f'flexjoint run: {PLANT} and {RECORDER} left the graph (run {state or "ended"}): '
          'stopping the nodes here', file=sys.stderr)
    return True, None


class WaitReport:
    """What ``--wait-subscribers`` waits for: the topic and how many have matched."""

    def __init__(self, wanted: int, internal: int, namespace: str = topics.ROOT):
        self.wanted = int(wanted or 0)
        self.topic = topics.resolve(namespace, topics.ESTIMATED_WRENCH)
        # the graph's own subscribers started here: the recorder, the axis controller
        self.internal = int(internal)
        self.matched = 0
        self.started = False
        self.last_print = time.monotonic()

    def report(self, progress) -> None:
        if self.started or not self.wanted:
            return
        if progress.state.get('state') in ('running', 'finished'):
            # the plant starts only once the observer has them all: this process's own
            # view of the graph may lag behind
            self.matched = max(self.matched, self.wanted)
            self.started = True
            print(f'flexjoint run: {self.describe()}; starting', file=sys.stderr, flush=True)
            return
        count = progress.node.count_subscribers(self.topic)
        self.matched = max(0, count - self.internal)
        now = time.monotonic()
        if now - self.last_print >= PROGRESS_PERIOD_S:
            self.last_print = now
            print(f'flexjoint run: waiting: {self.describe()}', file=sys.stderr, flush=True)

    def ran(self) -> None:
        """Say once that the run went through: step 0 was held until they had matched."""
        if self.wanted and not self.started:
            self.matched, self.started = self.wanted, True
            print(f'flexjoint run: {self.describe()}; ran', file=sys.stderr, flush=True)

    def describe(self) -> str:
        return (f'--wait-subscribers {self.wanted}: {self.matched} of {self.wanted} external '
                f'subscribers of {self.topic} matched')

    def gave_up(self, error) -> bool:
        """Return True if the run failed waiting for the subscribers, before step 0."""
        return bool(self.wanted) and not self.started and 'start timeout' in str(error)


class RateWatch:
    """``--rate R``: warn on stderr when the graph runs slower than R x real time."""

    PERIOD_S = 2.0

    def __init__(self, rate, dt_ns: int = 100_000):
        self.rate = rate
        self.dt_ns = dt_ns
        self.started = None
        self.last_print = 0.0

    def check(self, progress) -> None:
        if not self.rate or progress.state.get('state') != 'running':
            return
        now = time.monotonic()
        if self.started is None:
            self.started = now
            return
        wall = now - self.started
        if wall < self.PERIOD_S or now - self.last_print < self.PERIOD_S:
            return
        # /clock comes every clock_every steps: allow one period of it
        sim_s = ns_to_s(progress.sim_ns + progress.state.get('clock_every', 10) * self.dt_ns)
        if sim_s < HELD_FRACTION * self.rate * wall:
            self.last_print = now
            print(f'flexjoint run: warning: falling behind --rate {self.rate:g}: the graph runs '
                  f'at {ns_to_s(progress.sim_ns) / wall:.3g} x real time '
                  '(bench/rate_hold.py measures the rate it holds)', file=sys.stderr,
                  flush=True)
