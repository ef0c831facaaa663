"""
``flexjoint`` ends with its run's status, whatever its own participant's teardown would do.

Fast DDS 2.14 can deadlock in a participant (eProsima/Fast-DDS#6502): destroying an entity
then waits for ever inside rclpy's call, holding the GIL, so nothing of the process runs
again. The runner of a TLS split hung so after its run, with a complete bag
(ros/process_end.py, docs/decisions.md). The runner leaves its participant to the end of
the process, which ``os._exit`` ends once its output is flushed.
"""

import os
import subprocess
import sys

import pytest
from run_helpers import env, REPO
import yaml

from flexjoint_ros.bag.reader import custom_data


# The deadlock as a test makes it: ``node_name``'s destroy_node hangs in a C call that
# holds the GIL (ctypes.PyDLL keeps it) and does not return; other nodes are left alone.
def hang_in_destroy_node(node_name: str) -> str:
    return f"""
import ctypes
import sys

import rclpy.node

destroy_node = rclpy.node.Node.destroy_node


def hang(node):
    if node.get_name() == {node_name!r}:
        print('destroy_node of {node_name}: holding the GIL for ever', file=sys.stderr,
              flush=True)
        while True:
            ctypes.PyDLL(None).pause()
    return destroy_node(node)


rclpy.node.Node.destroy_node = hang
"""


# `flexjoint` as its executable runs it, with the runner's own node hanging so. The node
# processes are other interpreters, left as they are.
HANGING_TEARDOWN = hang_in_destroy_node('flexjoint_runner') + """
from flexjoint_ros.tools.cli import console_main

sys.argv[0] = 'flexjoint'
console_main()
"""

# `flexjoint run` interrupted after its run, while it prints its table (its signal handlers
# are gone by then): a KeyboardInterrupt, with the participant left.
INTERRUPTED_AFTER = """
import atexit
import sys

from flexjoint_ros.tools import analysis
from flexjoint_ros.tools.cli import console_main

atexit.register(lambda: print('atexit ran', file=sys.stderr, flush=True))


def interrupted(table):
    raise KeyboardInterrupt


analysis.format_table = interrupted
sys.argv[0] = 'flexjoint'
console_main()
"""

# Imported by every interpreter of the run through PYTHONPATH (sitecustomize): the
# recorder's node, once its bag is closed, hangs the same way. Only the recorder's process.
RECORDER_HANGS = ("import sys\n\nif 'flexjoint_ros.nodes.bag_recorder' in sys.orig_argv:\n"
                  + '\n'.join('    ' + line if line else line for line in
                               hang_in_destroy_node('bag_recorder').splitlines()) + '\n')

LEFT = """
import atexit
import sys
from flexjoint_ros.ros import process_end

atexit.register(lambda: print('atexit ran'))
if sys.argv[1] == 'left':
    process_end.leave(object())
print('the output', end='')
process_end.end_process(int(sys.argv[2]))
"""


@pytest.mark.graph
def test_the_runner_ends_with_its_status_when_its_teardown_would_hang(tmp_path):
    script = tmp_path / 'flexjoint_hanging_teardown.py'
    script.write_text(HANGING_TEARDOWN)
    bag = tmp_path / 'bag'
    cmd = [sys.executable, str(script), 'run', '--bag', str(bag), '--duration', '0.02',
           '--no-report', '--timeout', '120']
    # the guard is against a hang of the old code only: the run ends by itself in seconds
    proc = subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail('flexjoint run hung in its own teardown:\n' + err[-3000:])
    assert proc.returncode == 0, err[-3000:]
    assert 'holding the GIL' not in err     # its participant was never torn down
    assert f'bag: {bag}' in err
    assert out.startswith('scenario paper_milling'), out     # the table, flushed
    summary = yaml.safe_load(custom_data(bag)['flexjoint_ros.run_summary'])
    assert summary['complete'] and summary['steps'] == 201, summary


@pytest.mark.graph
def test_a_recorder_whose_teardown_hangs_after_its_bag_is_closed_ends_the_run_well(tmp_path):
    site = tmp_path / 'site'
    site.mkdir()
    (site / 'sitecustomize.py').write_text(RECORDER_HANGS)
    bag = tmp_path / 'bag'
    environment = env()
    environment['PYTHONPATH'] = os.pathsep.join([str(site), environment['PYTHONPATH']])
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', '0.02', '--no-report', '--timeout', '120']
    result = subprocess.run(cmd, cwd=REPO, env=environment, capture_output=True, text=True,
                            timeout=240)
    # it did hang: the runner ended it after the grace, knowing its status
    assert 'destroy_node of bag_recorder: holding the GIL' in result.stderr
    assert result.returncode == 0, result.stderr[-3000:]
    assert ('killed bag_recorder after 5 s (hung in teardown after reporting a status: '
            'bag_recorder)') in result.stderr
    assert result.stdout.startswith('scenario paper_milling'), result.stdout
    summary = yaml.safe_load(custom_data(bag)['flexjoint_ros.run_summary'])
    assert summary['complete'] and summary['steps'] == 201, summary


@pytest.mark.graph
def test_a_run_interrupted_after_it_ended_leaves_with_130_and_no_teardown(tmp_path):
    script = tmp_path / 'flexjoint_interrupted_after.py'
    script.write_text(INTERRUPTED_AFTER)
    bag = tmp_path / 'bag'
    result = subprocess.run([sys.executable, str(script), 'run', '--bag', str(bag),
                             '--duration', '0.01', '--no-report', '--timeout', '120'],
                            cwd=REPO, env=env(), capture_output=True, text=True, timeout=240)
    assert result.returncode == 130, result.stderr[-3000:]
    assert result.stderr.rstrip().endswith('flexjoint: interrupted by SIGINT'), \
        result.stderr[-3000:]
    # os._exit: the interpreter's exit, which would tear the participant down, never ran
    assert 'atexit ran' not in result.stderr
    summary = yaml.safe_load(custom_data(bag)['flexjoint_ros.run_summary'])
    assert summary['complete'] and summary['steps'] == 101, summary


@pytest.mark.parametrize('what, status, atexit_ran', [('left', 3, False),
                                                      ('nothing', 4, True)])
def test_a_process_that_left_its_participant_ends_flushed_without_the_exit(what, status,
                                                                           atexit_ran):
    result = subprocess.run([sys.executable, '-c', LEFT, what, str(status)], cwd=REPO,
                            env=env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == status
    # stdout is flushed before os._exit; the interpreter's exit (and what it would tear
    # down) runs only when nothing was left
    assert result.stdout == 'the output' + ('atexit ran\n' if atexit_ran else '')
