"""
A node started by the runner reports its exit status on a pipe before its teardown.

That teardown can deadlock in Fast DDS holding the GIL (ros/process_end.py); the runner
takes the reported status as the node's (tools/node_status.py). Here the pipe is read
as the runner reads it, from processes that report, close it unreported or write
garbage, and from a node that refuses a parameter.
"""

import os
import signal
import subprocess
import sys

from conftest import node_cli_args, REPO
from run_helpers import env, leased_domain_id

from flexjoint_ros.tools.node_status import NodeStatus

REPORTS = """
import sys
from flexjoint_ros.ros.spin import report_status, take_status_fd
fd = take_status_fd()
import os
assert os.environ.get('FLEXJOINT_STATUS_FD') is None   # not passed on to its children
if sys.argv[1] == 'report':
    report_status(fd, int(sys.argv[2]))
elif sys.argv[1] == 'garbage':
    os.write(fd, b'not a status')
sys.exit(int(sys.argv[3]))
"""


def start(status: NodeStatus, name: str, *args: str) -> subprocess.Popen:
    child_env, fds = status.child(name, env())
    proc = subprocess.Popen([sys.executable, '-c', REPORTS, *args], cwd=REPO, env=child_env,
                            pass_fds=fds)
    status.started(name)
    return proc


def test_the_reported_status_is_the_nodes_and_without_one_its_exit_status_is():
    status = NodeStatus()
    procs = {'reports': start(status, 'reports', 'report', '3', '0'),
             'silent': start(status, 'silent', 'none', '0', '5'),
             'garbage': start(status, 'garbage', 'garbage', '0', '6')}
    for proc in procs.values():
        proc.wait(timeout=60)
    # the pipe's content or end of file is there once the process has exited
    assert status.codes(procs) == {'reports': 3, 'silent': 5, 'garbage': 6}
    assert status.lingered(['reports', 'silent']) == ['reports']
    status.close()


def test_a_running_node_that_reported_is_ended_by_its_status():
    status = NodeStatus()
    # reports 0, then lingers as a hung teardown would
    child_env, fds = status.child('lingers', env())
    proc = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time\n'
         'from flexjoint_ros.ros.spin import report_status, take_status_fd\n'
         'report_status(take_status_fd(), 0)\nprint("reported", flush=True)\n'
         'time.sleep(600)'], cwd=REPO, env=child_env, pass_fds=fds, stdout=subprocess.PIPE,
        text=True)
    status.started('lingers')
    try:
        assert proc.stdout.readline() == 'reported\n'
        assert proc.poll() is None
        assert status.codes({'lingers': proc}) == {'lingers': 0}
    finally:
        proc.kill()
        proc.wait()
        status.close()


def test_a_running_node_that_did_not_report_is_running():
    status = NodeStatus()
    child_env, fds = status.child('runs', env())
    proc = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'],
                            cwd=REPO, env=child_env, pass_fds=fds)
    status.started('runs')
    try:
        assert status.codes({'runs': proc}) == {'runs': None}
    finally:
        proc.kill()
        proc.wait()
    # the kernel closed its end at its exit: end of file, and its exit status decides
    assert status.codes({'runs': proc}) == {'runs': -9}
    status.close()


def test_a_node_that_refuses_a_parameter_reports_2_before_its_teardown():
    status = NodeStatus()
    child_env, fds = status.child('observer', env(ROS_DOMAIN_ID=str(leased_domain_id())))
    args = node_cli_args('observer') + ['-p', 'observer.aa:=1500.0']
    proc = subprocess.Popen([sys.executable, '-m', 'flexjoint_ros.nodes.observer', *args],
                            cwd=REPO, env=child_env, pass_fds=fds, stderr=subprocess.PIPE,
                            text=True)
    status.started('observer')
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert status.reported('observer') == 2
    assert "'observer.aa'" in err
    status.close()


def test_a_node_started_by_hand_has_no_pipe_and_reports_nothing():
    os.environ.pop('FLEXJOINT_STATUS_FD', None)
    from flexjoint_ros.ros.spin import report_status, take_status_fd
    fd = take_status_fd()
    assert fd is None
    report_status(fd, 0)     # nothing to do, and no error


# A child that says when its SIGINT handler is in, then ends by itself (a node tearing
# down after its status): it prints SIGINT if one reaches it.
ENDS_BY_ITSELF = """
import signal, sys, time
signal.signal(signal.SIGINT, lambda *_: print('SIGINT', flush=True))
print('ready', flush=True)
time.sleep(0.3)
"""


def test_the_runner_sends_no_sigint_to_a_node_that_reported():
    from flexjoint_ros.tools.runner import terminate_children
    procs = {name: subprocess.Popen([sys.executable, '-c', ENDS_BY_ITSELF],
                                    stdout=subprocess.PIPE, text=True, start_new_session=True)
             for name in ('reported', 'running')}
    for proc in procs.values():
        assert proc.stdout.readline() == 'ready\n'
    # the reported one only tears down: a SIGINT would land in a destructor and abort it
    assert terminate_children(procs, reported={'reported'}) == []
    assert procs['reported'].stdout.read() == ''
    assert procs['running'].stdout.read() == 'SIGINT\n'
    assert [p.returncode for p in procs.values()] == [0, 0]


# A node class that ends at once, run by main_for with a status pipe: what handles SIGINT
# and SIGTERM once main_for has returned, in the interpreter's exit.
ENDS_AT_ONCE = """
import signal
import rclpy.node
from flexjoint_ros.ros.spin import main_for


class Ends(rclpy.node.Node):
    NODE_NAME = 'ends_at_once'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.exit_code = 0


code = main_for(Ends, ['ends'])
print(code, signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
      signal.getsignal(signal.SIGTERM) is signal.SIG_IGN)
"""


def _default_signals():
    """In the child: the dispositions of a shell's program (a pytest worker ignores SIGINT)."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_DFL)


def test_a_node_that_reported_ignores_signals_in_its_exit():
    status = NodeStatus()
    child_env, fds = status.child('ends', env(ROS_DOMAIN_ID=str(leased_domain_id())))
    proc = subprocess.run([sys.executable, '-c', ENDS_AT_ONCE], cwd=REPO, env=child_env,
                          pass_fds=fds, capture_output=True, text=True, timeout=60,
                          preexec_fn=_default_signals)
    status.started('ends')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == '0 True True\n'
    assert status.reported('ends') == 0
    status.close()
    # started by hand (no pipe): Ctrl-C in its exit is the default, as for any program
    proc = subprocess.run([sys.executable, '-c', ENDS_AT_ONCE], cwd=REPO,
                          env=env(ROS_DOMAIN_ID=str(leased_domain_id())),
                          capture_output=True, text=True, timeout=60,
                          preexec_fn=_default_signals)
    assert proc.stdout == '0 False False\n', proc.stderr
