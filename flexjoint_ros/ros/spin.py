"""
The one ``main()`` of every node: init, build, spin, and end cleanly with an exit code.

Spins an EventsExecutor with ``spin_once(timeout_sec=...)`` (its ``spin()``
hangs in this build of rclpy), falling back to SingleThreadedExecutor. A node
sets ``exit_code`` to end the run; a bad parameter ends it at start with a
fatal message naming the parameter and exit status 2.
"""

import faulthandler
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions, uninstall_signal_handlers

from .parameter_check import init_process, refuse_unknown_parameters
from .parameters import ParameterError
from .runtime_changes import guard


def make_executor(context=None):
    """EventsExecutor where it works, else SingleThreadedExecutor."""
    if os.environ.get('FLEXJOINT_EXECUTOR', 'events') == 'single_threaded':
        return SingleThreadedExecutor(context=context)
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except Exception:  # noqa: BLE001 - any failure: use the portable executor
        return SingleThreadedExecutor(context=context)


# The write end of the runner's pipe for this node's exit status (tools/node_status.py):
# set only in a node the runner started, taken out of the environment at once.
STATUS_FD_ENV = 'FLEXJOINT_STATUS_FD'


def take_status_fd():
    """Return the status pipe's descriptor the runner gave this process, or None."""
    value = os.environ.pop(STATUS_FD_ENV, None)
    try:
        return int(value) if value is not None else None
    except ValueError:
        return None


def report_status(fd, code: int) -> None:
    """
    Write ``code`` to the runner's status pipe ``fd`` (None: started by hand, nothing to do).

    Called once the node's work is done (a recorder's bag closed), before its teardown:
    that teardown can deadlock in Fast DDS holding the GIL (ros/process_end.py), and the
    runner then takes this status as the node's and ends the process after its grace.
    """
    if fd is None:
        return
    try:
        os.write(fd, f'{int(code)}\n'.encode())
    except OSError:     # the runner went away: nobody to tell
        pass
    finally:
        try:
            os.close(fd)
        except OSError:
            pass


# How long spin_for() keeps taking callbacks before its caller looks at the run again.
# One spin_once runs one callback; checking exit codes and the context after each cost
# a fifth of a single-process run's time (bench/graph_speed.py --profile).
BATCH_S = 0.02


def spin_for(executor, duration_s: float = BATCH_S, timeout_s: float = BATCH_S) -> None:
    """
    Run callbacks for about ``duration_s`` of wall time (at least one wait).

    ``spin_once(timeout_sec=...)`` in a loop: EventsExecutor.spin() hangs in this build.
    """
    deadline = time.monotonic() + duration_s
    spin_once = executor.spin_once
    spin_once(timeout_sec=timeout_s)
    while time.monotonic() < deadline:
        spin_once(timeout_sec=timeout_s)


def spin_nodes(nodes, executor, timeout_s: float = 0.1, stop=None) -> int:
    """Spin until a node sets ``exit_code``, the context shuts down or ``stop`` has a signal."""
    for node in nodes:
        executor.add_node(node)
    context = executor.context
    while context.ok() and (stop is None or stop.signum is None):
        spin_for(executor, BATCH_S, min(timeout_s, BATCH_S))
        codes = [n.exit_code for n in nodes if getattr(n, 'exit_code', None) is not None]
        if codes:
            return max(codes)
    return 0


class StopSignals:
    """
    SIGINT and SIGTERM only set ``signum`` (the first one): the spin loop ends between callbacks.

    rclpy's own handlers shut the context down at once, under a running callback,
    whose next publish then fails ("publisher's context is invalid"); the
    EventsExecutor logs that as a FATAL trace before anything can catch it. A
    KeyboardInterrupt raised by the signal would land in a running callback the same
    way. The node processes and the runner both stop through this.
    """

    def __init__(self, signums=(signal.SIGINT, signal.SIGTERM)):
        self.signum = None
        uninstall_signal_handlers()
        self._previous = {s: signal.signal(s, self._handle) for s in signums}

    def _handle(self, signum, frame) -> None:
        self.signum = self.signum or signum

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def main_for(node_class, args=None) -> int:
    """
    Run one node class as a process: the body of each node module's ``main()``.

    Optional parts of a node class: ``CHECKS_OWN_PARAMETER_NAMES`` (it refuses unknown
    names itself, while it is built), ``ended_by(cause)`` (told the signal's name when a
    signal, not the node, ended the run) and ``close()`` (called before it is destroyed).
    """
    # `kill -USR1 <pid>` prints every thread's Python stack: what a stuck node is doing
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    status_fd = take_status_fd()
    # no rclpy handlers to take down: StopSignals takes SIGINT and SIGTERM
    if not init_process(node_class.NODE_NAME, args,
                        signal_handler_options=SignalHandlerOptions.NO):
        report_status(status_fd, 2)
        return 2
    stop = StopSignals()
    node = None
    executor = None
    code = 0
    raised = True       # until the body below ends with a code: an exception escapes, status 1
    try:
        node = node_class()
        if not getattr(node_class, 'CHECKS_OWN_PARAMETER_NAMES', False):
            refuse_unknown_parameters(node, args)
        # after every declaration: refuse retunes for the run, or record each one
        guard(node)
        executor = make_executor()
        code = spin_nodes([node], executor, stop=stop)
        ended_by = getattr(node, 'ended_by', None)
        if ended_by is not None and stop.signum is not None and node.exit_code is None:
            ended_by(signal.Signals(stop.signum).name)
        raised = False
    except ParameterError as error:
        rclpy.logging.get_logger(node_class.NODE_NAME).fatal(str(error))
        code, raised = 2, False
    except (KeyboardInterrupt, ExternalShutdownException):
        code, raised = getattr(node, 'exit_code', None) or 0, False
    except Exception:  # noqa: BLE001 - decided by the context below
        # SIGINT shuts the context down under a running callback, whose next publish
        # then raises: that is a clean shutdown, not a failure.
        if rclpy.ok():
            raise
        code, raised = getattr(node, 'exit_code', None) or 0, False
    finally:
        closed = False
        try:
            close = getattr(node, 'close', None) if node is not None else None
            if close is not None:
                close()
            closed = True
        finally:
            # the node's work is done: its status goes to the runner before the teardown
            report_status(status_fd, code if closed and not raised else 1)
        if node is not None:
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
        if status_fd is not None:
            # Reported: the run has this node's status and only waits for the process to
            # end, SIGKILLing it after its grace. A signal now would land in a destructor
            # at exit, where a KeyboardInterrupt aborts the interpreter with a core dump.
            for signum in (signal.SIGINT, signal.SIGTERM):
                signal.signal(signum, signal.SIG_IGN)
    return code


def exit_with(node_class) -> None:
    """``sys.exit`` with the code of :func:`main_for` (for console scripts)."""
    sys.exit(main_for(node_class, sys.argv))
