"""
``flexjoint run``: the whole graph, one process per node (or one process), recorded.

Starts every node with its YAML files, waits for discovery (the plant's start
condition), shows progress on stderr, tears everything down (SIGINT, then
SIGKILL after a grace period), and leaves a bag and the results table. The nodes
and the runner use UDP only (ros/transport.py: no shared memory), so a killed
node leaves no /dev/shm file behind. Each run gets a free DDS domain with
discovery confined to this machine, so two runs never see each other.
"""

from contextlib import contextmanager
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import yaml

from .. import __version__
from ..param_files import (
    NODE_NAMES,
    node_parameters,
    node_section,
    parameter_files,
    VISUALIZER,
)
from ..ros import process_end, run_key, runtime_changes, tls, topics, transport
from ..ros.gateway_link import NODE_NAME as GATEWAY
from .domains import DomainLease, free_domain_id
from .node_status import NodeStatus
from .preflight import check_run, check_run_apart, NodeRefusedError, RefusedRunError
from .run_errors import RunError, RunInterruptedError
from .run_watch import PLANT, Progress, RECORDER, WaitReport, watch

GRACE_S = 5.0
# the visualizer's niceness: on 2 cores it takes the CPU the lockstep leaves
VISUALIZER_NICENESS = 10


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
              robots=(None, None), gateway=None) -> tuple:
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
    ``gateway`` (tools/gateway_run.GatewayPlan) adds the gateway's section and counts it
    among the subscribers of what it exposes.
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
    if gateway is not None:
        from ..nodes.plant_simulator import DEFAULT_NODES
        gateway.apply(overrides, DEFAULT_NODES)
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


def _visualizer_start() -> None:
    """Start the visualizer below the lockstep's priority: it may lag, they must not."""
    _die_with_parent()
    os.nice(VISUALIZER_NICENESS)


def _gateway_start() -> None:
    """Start the gateway below the lockstep's priority, above the visualizer's."""
    from .gateway_run import GATEWAY_NICENESS
    _die_with_parent()
    os.nice(GATEWAY_NICENESS)


def _die_with_parent() -> None:
    """In a child, before exec: get SIGTERM when the runner dies, however it dies."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def terminate_children(procs: dict, reported=()) -> list:
    """
    SIGINT every live child, SIGKILL what is left after the grace period; return killed.

    ``reported``: the children that reported their status (tools/node_status.py) are
    done and only tearing down; a SIGINT there lands in a destructor, where it aborts
    the interpreter ('pybind11::error_already_set', a core dump on stderr): they get
    the grace to end on their own.
    """
    for name, proc in procs.items():
        if proc.poll() is None and name not in reported:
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
              robots=(None, None), no_retune: bool = False,
              allow_retune: bool = False, expose=(), certs=None,
              leave_participant: bool = False) -> Path:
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
    ``no_retune`` refuses runtime parameter changes for the run; ``allow_retune`` takes
    them on a run reachable from the network (ros/runtime_changes.refusal, the rule).
    With ``discovery`` 'subnet' and the whole graph here, the graph stays on a private
    loopback domain and only the gateway (tools/gateway_run.py) is on ``domain_id``,
    republishing estimated_wrench and the outputs of ``expose``.
    ``certs`` (a host directory of ``flexjoint certs``) runs the ``nodes`` of a graph
    split over hosts on TLS-authenticated TCP only (ros/tls.py); ``nodes`` with
    ``discovery`` 'subnet' and no ``certs`` is refused (ValueError).
    ``leave_participant``: the runner's own participant (of the node processes' run) is
    not torn down but left to the process's end (ros/process_end.py: the command's, which
    then ends with ``os._exit``); for a process that runs one graph and exits.
    """
    namespace = topics.namespace(namespace)
    tls.refuse_split(nodes, discovery, certs, single_process, foxglove_port)
    tls_host = tls.TlsHost(certs) if certs is not None else None
    split = bool(nodes)
    retune_refusal = runtime_changes.refusal(discovery, no_retune, allow_retune,
                                             certs is not None)
    nodes = [n for n in check_nodes(nodes) if visualizer or n != VISUALIZER]
    live_args = (None if foxglove_port is None
                 else live_view_arguments(foxglove_port, discovery, namespace))
    if rate is not None and not rate > 0.0:
        raise ValueError(f'--rate must be > 0, got {rate}')
    gateway_mode = discovery == 'subnet' and not split
    if expose and not gateway_mode:
        raise ValueError('--expose needs --discovery subnet and the whole graph here (no '
                         '--nodes): it chooses what the gateway republishes on the network')
    gateway = None
    if gateway_mode:
        if single_process:
            raise ValueError('--single-process with --discovery subnet: the gateway runs as '
                             'processes of its own; leave out --single-process')
        from .gateway_run import GatewayPlan
        gateway = GatewayPlan(expose, peers, wait_subscribers, VISUALIZER in nodes, namespace)
    if domain_id is None:
        lease = free_domain_id()
    else:
        # a fixed id is the user's choice; hold its lock if we can, so runners avoid it
        lease = DomainLease.try_acquire(domain_id) or DomainLease(domain_id, None)
    if gateway is not None:
        # the graph on a private domain, confined to this host; the network gets the gateway
        gateway.network_domain = lease.domain
        network_lease, lease = lease, free_domain_id()
        discovery, peers = 'localhost', ()
    overrides_file, _ = build_run(scenario_file, bag_path, duration_s,
                                  0 if gateway else wait_subscribers, rate, wait_timeout_s,
                                  correction, observer_params, namespace, VISUALIZER in nodes,
                                  robots, gateway)
    # loopback UDP only, discovery on this machine (ros/transport.py says why)
    env = transport.graph_environment(domain_id=lease.domain, discovery=discovery,
                                      peers=peers)
    # the run's own writers of run_state and parameter_changes sign with this key (a
    # split graph shares one: the user's FLEXJOINT_RUN_KEY, ros/run_key.py)
    if tls_host is not None and not env.get(run_key.ENV):
        # the run's shared key, made with the certificates (flexjoint certs)
        env[run_key.ENV] = tls_host.run_key
    if split and not env.get(run_key.ENV):
        print(f'flexjoint run: a split graph: give every part the same {run_key.ENV} (64 hex '
              "digits), or each part drops the other's run_state and parameter_changes as "
              'foreign', file=sys.stderr)
    env[run_key.ENV] = env.get(run_key.ENV) or run_key.new_key()
    env.update(runtime_changes.environment(retune_refusal))
    node_env = None
    if tls_host is not None:
        env_of = tls.write_environment(tls_host, lease.domain, overrides_file.parent / 'tls')
        env, node_env = env_of(env, tls.RUNNER), (lambda node: env_of(env, node))
    # this process's own rclpy node (progress) joins the same domain
    transport.apply_to_this_process(env)
    if gateway is not None:
        print(gateway.describe(lease.domain), file=sys.stderr)
    elif (discovery != 'localhost' or split) and tls_host is None:
        print(f'flexjoint run: discovery {discovery}'
              + (f', static peers {env["ROS_STATIC_PEERS"]}' if env.get('ROS_STATIC_PEERS')
                 else '') + f'; nodes here: {", ".join(nodes)}', file=sys.stderr)
    waits = WaitReport(wait_subscribers, 0 if gateway else (
        (RECORDER in nodes) + ('axis_controller' in nodes) + (VISUALIZER in nodes)), namespace)

    def arguments(node: str) -> list:
        return node_arguments(node, scenario_file, overrides_file, namespace, robots)

    try:
        # before any process, in a domain of its own: a refusal is the only line printed
        scratch = free_domain_id()
        try:
            if tls_host is None:
                check_run(arguments, bag_path, scratch.domain)
            else:
                # apart, on loopback UDP: not on this process's TLS port (preflight.py)
                check_run_apart(arguments, bag_path, scratch.domain,
                                transport.graph_environment(domain_id=scratch.domain))
        finally:
            scratch.release()
        if tls_host is not None:
            print(f'flexjoint run: TLS only, this host {tls_host.name} ({tls_host.address}) '
                  'of ' + ', '.join(f'{n} ({a})' for n, a in tls_host.hosts)
                  + f'; nodes here: {", ".join(nodes)}', file=sys.stderr)
        print(f'flexjoint run: ROS_DOMAIN_ID={lease.domain}'
              + (f', namespace {namespace}' if namespace != topics.ROOT else '')
              + f', bag {bag_path}', file=sys.stderr)
        if single_process:
            _run_single_process(arguments, env, timeout_s, namespace, nodes, live_args)
        else:
            _run_processes(arguments, env, timeout_s, nodes, waits, rate, namespace, live_args,
                           arguments(GATEWAY) if gateway else None, node_env,
                           leave_participant)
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
        if gateway is not None:
            network_lease.release()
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


def _run_processes(arguments, env, timeout_s, nodes=NODE_NAMES, waits=None, rate=None,
                   namespace: str = topics.ROOT, live_args=None, gateway_args=None,
                   node_env=None, leave_participant: bool = False) -> None:
    """
    Start each node of ``nodes`` as a process with ``arguments(node)``; watch the run.

    ``live_args``: the ROS arguments of the Foxglove live view, started beside the graph;
    ``gateway_args`` those of the gateway (``--discovery subnet``).
    ``node_env(node)``: a node's own environment (a TLS run's profile), else ``env``.
    ``leave_participant``: this process's participant is left to its end, not torn down
    (ros/process_end.py says why).
    """
    import rclpy
    from rclpy.context import Context

    from ..ros.spin import make_executor, StopSignals

    procs = {}
    # each node reports its status before its teardown, which can hang (tools/node_status.py)
    status = NodeStatus()
    # a SIGTERM to the runner tears the graph down like Ctrl-C: no orphans
    stop = StopSignals()
    order = [n for n in [RECORDER] + [n for n in NODE_NAMES if n != RECORDER] if n in nodes]
    context = Context()
    # the CLI's own arguments (`-p method:=kalman`) are not ROS arguments of this process
    rclpy.init(context=context, args=[])
    progress = Progress(context, namespace, run_key.key_from_environment(env))
    executor = make_executor(context)
    executor.add_node(progress.node)
    failure = None
    try:
        for node in order:
            cmd = [sys.executable, '-m', f'flexjoint_ros.nodes.{node}', *arguments(node)]
            child_env, status_fds = status.child(node, node_env(node) if node_env else env)
            procs[node] = subprocess.Popen(
                cmd, env=child_env, start_new_session=True, pass_fds=status_fds,
                preexec_fn=_visualizer_start if node == VISUALIZER else _die_with_parent)
            status.started(node)
        if live_args is not None:
            from .live_view import NODE_NAME as LIVE_VIEW
            procs[LIVE_VIEW] = subprocess.Popen(
                [sys.executable, '-m', 'flexjoint_ros.tools.live_view', *live_args], env=env,
                start_new_session=True, preexec_fn=_visualizer_start)
        if gateway_args is not None:
            from .gateway_run import NetworkCount
            child_env, status_fds = status.child(GATEWAY, env)
            procs[GATEWAY] = subprocess.Popen(
                [sys.executable, '-m', 'flexjoint_ros.nodes.gateway', *gateway_args],
                env=child_env, start_new_session=True, pass_fds=status_fds,
                preexec_fn=_gateway_start)
            status.started(GATEWAY)
            waits.counter = NetworkCount(progress.node, namespace)
        failure = watch(executor, progress, timeout_s,
                         lambda: status.codes(procs), waits, rate, stop)
    except KeyboardInterrupt:
        failure = RunInterruptedError(signal.SIGINT)
    except RunInterruptedError as interrupted:
        failure = interrupted
    finally:
        killed = terminate_children(procs, status.reporters())
        stop.restore()
        if leave_participant:
            # its teardown can deadlock in Fast DDS, holding the GIL (ros/process_end.py)
            process_end.leave(context, executor, progress)
        else:
            executor.shutdown()
            progress.node.destroy_node()
            rclpy.try_shutdown(context=context)
        if killed:
            lingered = status.lingered(killed)
            print(f'flexjoint run: killed {", ".join(killed)} after {GRACE_S:g} s'
                  + (f' (hung in teardown after reporting a status: {", ".join(lingered)})'
                     if lingered else ''), file=sys.stderr)
        codes = status.codes(procs)
        status.close()
    refuse_if_unstarted(failure, progress, codes)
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
    progress = Progress(context, namespace, run_key.key_from_environment(env))
    executor.add_node(progress.node)
    try:
        for name in names:
            module = importlib.import_module(f'flexjoint_ros.nodes.{name}')
            cls = next(c for c in vars(module).values()
                       if isinstance(c, type) and getattr(c, 'NODE_NAME', None) == name)
            # the nodes read the run key and the retune rule from the environment, as
            # the processes of a graph do: this process's only while they are built
            with _run_environment(env):
                nodes[name] = cls(context=context, use_global_arguments=False,
                                  cli_args=arguments(name))
                refuse_unknown_parameters(nodes[name], arguments(name))
                runtime_changes.guard(nodes[name])
            executor.add_node(nodes[name])
        if live_args is not None:
            from .live_view import FoxgloveViewNode, NODE_NAME as LIVE_VIEW
            name = LIVE_VIEW
            nodes[name] = FoxgloveViewNode(context=context, use_global_arguments=False,
                                           cli_args=live_args)
            executor.add_node(nodes[name])
        failure = watch(executor, progress, timeout_s,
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


@contextmanager
def _run_environment(env: dict):
    """Set the run's key and retune rule in ``os.environ`` for a block, then restore them."""
    keys = (run_key.ENV, runtime_changes.ENV)
    saved = {k: os.environ.pop(k, None) for k in keys}
    os.environ.update({k: env[k] for k in keys if env.get(k)})
    try:
        yield
    finally:
        for key in keys:
            os.environ.pop(key, None)
        os.environ.update({k: v for k, v in saved.items() if v is not None})


def check_nodes(nodes) -> list:
    """Return the nodes to start here (default all), in NODE_NAMES order; ValueError if bad."""
    if not nodes:
        return list(NODE_NAMES)
    unknown = sorted(set(nodes) - set(NODE_NAMES))
    if unknown:
        raise ValueError(f'--nodes: unknown {", ".join(unknown)}; the graph\'s nodes are '
                         + ', '.join(NODE_NAMES))
    return [n for n in NODE_NAMES if n in nodes]






