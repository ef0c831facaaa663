"""
``flexjoint run``'s check of the whole parameter set before any process starts.

Every node of the graph is built in-process, in a throwaway rclpy context,
from exactly the arguments its process will be given, so the nodes' own
declare/validate code refuses a bad value (no second copy of the rules). No
node is spun, so nothing is published; the recorder writes into a private
temporary directory, and the bag path itself is only probed (created and
removed at once), so no bag is left. A refusal is one line, exit status 2.
"""

import difflib
import importlib
from pathlib import Path
import tempfile

from ..param_files import NODE_NAMES
from ..ros.parameter_check import parameter_sources, refuse_unknown_parameters
from ..ros.parameters import ParameterError

RECORDER = 'bag_recorder'


class RefusedRunError(ParameterError):
    """A run refused before (or while) its nodes start: bad input, exit status 2."""


class NodeRefusedError(RefusedRunError):
    """A node process refused its parameters at start; ``bag_created``: the recorder had not."""

    def __init__(self, message: str, bag_created: bool):
        super().__init__(message)
        self.bag_created = bag_created


def node_class(name: str):
    """Return the node class of ``flexjoint_ros.nodes.<name>``."""
    module = importlib.import_module(f'flexjoint_ros.nodes.{name}')
    return next(c for c in vars(module).values()
                if isinstance(c, type) and getattr(c, 'NODE_NAME', None) == name)


def logger_name(node: str, args: list) -> str:
    """
    Return the rcl logger name of ``node`` started with ROS arguments ``args``.

    rcl names a node's logger after its full name with dots (``robot1.bag_recorder`` in
    ``-r __ns:=/robot1``); quieting the bare name missed every namespaced node.
    """
    namespaces = [a.split(':=', 1)[1] for a in args if a.startswith('__ns:=')]
    prefix = namespaces[-1].strip('/').replace('/', '.') if namespaces else ''
    return f'{prefix}.{node}' if prefix else node


def probe_bag_path(bag_path: Path) -> None:
    """Raise RefusedRunError unless ``bag_path`` is new and this process can create it."""
    bag_path = Path(bag_path)
    if bag_path.exists():
        raise RefusedRunError(f'--bag {bag_path}: exists already; choose another')
    try:
        bag_path.mkdir()
        bag_path.rmdir()
    except OSError as error:
        raise RefusedRunError(f'--bag {bag_path}: cannot create it: '
                         f'{error.strerror or error}') from None


def check_run(arguments_of, bag_path: Path, domain_id: int = None) -> None:
    """
    Build every node from ``arguments_of(node_name)`` (its ROS arguments); raise RefusedRunError.

    Refused: what a node refuses at start (a bad value or type, an unknown name
    of its own), a name in a shared section (``/**``) that no node declares,
    and a bag path that cannot be created. ``domain_id``: where the throwaway
    nodes live, not the run's own domain: in a graph split over hosts they were
    seen there by the other side as its plant and recorder, leaving.
    """
    import rclpy
    from rclpy.context import Context
    import rclpy.logging
    from rclpy.parameter import Parameter

    probe_bag_path(bag_path)
    context = Context()
    rclpy.init(context=context, args=[],
               **({'domain_id': int(domain_id)} if domain_id is not None else {}))
    declared = set()
    shared = []
    try:
        with tempfile.TemporaryDirectory(prefix='flexjoint_preflight_') as tmp:
            for name in NODE_NAMES:
                args = arguments_of(name)
                extra = {}
                if name == RECORDER:
                    # the real path is probed above; this bag is thrown away with tmp
                    extra['parameter_overrides'] = [
                        Parameter('bag_path', value=str(Path(tmp) / 'bag'))]
                # the nodes' info lines (e.g. 'recording ... into') would describe no run
                logger = logger_name(name, args)
                rclpy.logging.set_logger_level(logger, rclpy.logging.LoggingSeverity.WARN)
                node = None
                try:
                    node = node_class(name)(context=context, use_global_arguments=False,
                                            cli_args=args, **extra)
                    refuse_unknown_parameters(node, args)
                    declared |= set(node.get_parameters_by_prefix(''))
                    shared += [(n, source) for n, source, scope in parameter_sources(node, args)
                               if scope == 'shared']
                except ParameterError as error:
                    raise RefusedRunError(f'{name}: {error}') from None
                finally:
                    if node is not None:
                        getattr(node, 'close_bag', lambda: None)()
                        node.destroy_node()
                    rclpy.logging.set_logger_level(logger, rclpy.logging.LoggingSeverity.UNSET)
    finally:
        rclpy.try_shutdown(context=context)
    stray = {}
    for name, source in shared:
        if name not in declared:
            stray.setdefault(name, source)
    if stray:
        raise RefusedRunError('unknown parameter' + ('s ' if len(stray) > 1 else ' ') + ', '.join(
            f'{name!r} (in {source}{_hint(name, declared)})' for name, source in stray.items())
            + ': no node of the graph declares ' + ('them' if len(stray) > 1 else 'it'))


def _hint(name: str, declared) -> str:
    close = difflib.get_close_matches(name, sorted(declared), n=1)
    return f"; did you mean '{close[0]}'?" if close else ''


def _check_run_in_child(arguments: dict, bag_path: Path, domain_id: int, env: dict,
                        send) -> None:
    """Run check_run under ``env`` (the child of :func:`check_run_apart`); send its refusal."""
    from ..ros import transport

    transport.apply_to_this_process(env)
    try:
        check_run(arguments.__getitem__, bag_path, domain_id)
        send.send(None)
    except RefusedRunError as error:
        send.send(str(error))
    except BaseException as error:  # noqa: BLE001 - said in the parent, in one line
        send.send(f'the preflight check failed: {type(error).__name__}: {error}')


def check_run_apart(arguments_of, bag_path: Path, domain_id: int, env: dict,
                    timeout_s: float = 120.0) -> None:
    """
    Run check_run in a new interpreter with the middleware environment ``env``.

    For a TLS run (ros/tls.py): Fast DDS loads its profile once per process, and a
    throwaway participant on the runner's own port left the remote side holding a link
    of that port, so that the runner's real participant, on the same port after it, was
    refused by every peer for the whole run. The child takes the loopback profile
    instead; its refusal comes back as one line. A new interpreter, not a fork: a fork
    of a process whose middleware threads already run (a second run in one process)
    hung in the child on a lock one of those threads held. ``timeout_s`` bounds the
    wait on the child, which imports rclpy and builds every node (about 2 s).
    """
    import multiprocessing

    arguments = {name: list(arguments_of(name)) for name in NODE_NAMES}
    context = multiprocessing.get_context('spawn')
    receive, send = context.Pipe(duplex=False)
    proc = context.Process(target=_check_run_in_child,
                           args=(arguments, Path(bag_path), domain_id, env, send), daemon=True)
    proc.start()
    send.close()
    try:
        if not receive.poll(timeout_s):
            proc.kill()
            refusal = f'the preflight check gave no answer in {timeout_s:g} s'
        else:
            refusal = receive.recv()
    except EOFError:
        proc.join()
        refusal = f'the preflight check died (exit status {proc.exitcode})'
    proc.join()
    if refusal is not None:
        raise RefusedRunError(refusal)
