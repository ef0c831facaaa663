"""
What the commands leave behind and say: clean stderr, no temporary files, exit codes, --out.

One short run (0.3 s: the path does not reach the stock) by the real runner, shared with
the session (conftest.short_recorded_run, in one process); the session's multi-process run
for a clean stderr of every node process; a second run is stopped with SIGINT as Ctrl-C
would.
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import tempfile

from cli_helpers import (
    cli_in_process,
    draw_no_report_figures,
    IdleExecutor,
    IdleProgress,
    interrupted_run,
)
import pytest
from run_helpers import env, REPO

from flexjoint_ros.tools import cli as flexjoint_cli, run_errors, run_watch, runner

NOISE = ('Traceback', 'FATAL', 'context is invalid', 'Error occurred at')
NO_CUT = ': no cut: the path does not reach the stock in the 0.3000 s recorded; ' \
    'no window to measure'


@pytest.fixture(scope='module')
def short_run(short_recorded_run):
    """Return (bag, stderr) of the session's 0.3 s run through the graph (read-only)."""
    bag, result = short_recorded_run
    return bag, result.stderr


def _leftover_run_dirs(bag) -> list:
    """Return the runner's temporary directories that belong to the run into ``bag``."""
    return [p for p in Path(tempfile.gettempdir()).glob('flexjoint_run_*')
            if (p / 'runner.yaml').is_file() and str(bag) in (p / 'runner.yaml').read_text()]


def test_a_successful_run_has_no_trace_on_stderr(short_run, recorded_run):
    """Neither the runner nor a node process says more than its lines (both layouts)."""
    for stderr in (short_run[1], recorded_run[1].stderr):
        assert 'closed bag' in stderr
        assert not [word for word in NOISE if word in stderr], stderr[-3000:]


def test_a_run_leaves_no_temporary_directory(short_run):
    bag, _ = short_run
    assert _leftover_run_dirs(bag) == []


def test_a_failed_run_leaves_no_temporary_directory(tmp_path, monkeypatch):
    def fail(*args):
        raise runner.RunError('node observer exited with status 2')

    monkeypatch.setattr(runner, '_run_processes', fail)
    with pytest.raises(runner.RunError):
        runner.run_graph(bag_path=tmp_path / 'bag')
    assert _leftover_run_dirs(tmp_path / 'bag') == []


@pytest.mark.graph
def test_ctrl_c_of_a_run_exits_130_and_says_so_in_one_line(tmp_path):
    bag = tmp_path / 'ctrl_c'
    code, stderr = interrupted_run(bag, signal.SIGINT, 0.05)
    assert code == 130, stderr[-3000:]
    assert stderr.strip().splitlines()[-1] == 'flexjoint run: interrupted by SIGINT'
    assert not [word for word in NOISE if word in stderr], stderr[-3000:]


def test_sigterm_is_128_plus_its_number():
    assert runner.RunInterruptedError(signal.SIGTERM).exit_status == 143
    assert str(runner.RunInterruptedError(signal.SIGTERM)) == 'interrupted by SIGTERM'


def test_a_killed_node_is_named_with_its_signal():
    codes = {name: None for name in runner.NODE_NAMES}
    codes['observer'] = -signal.SIGKILL
    failure = run_watch.watch(IdleExecutor(), IdleProgress(), 5.0, lambda: codes)
    assert failure == 'node observer was killed by SIGKILL'
    assert run_errors.exit_status_text(3) == 'exited with status 3'


def test_no_cut_is_said_in_the_same_line_by_every_command(short_run, tmp_path, capfd,
                                                          monkeypatch):
    bag, stderr = short_run
    assert f'{bag}{NO_CUT}' in stderr.splitlines()
    # the question is each command's line, in this process; not the report's figures
    draw_no_report_figures(monkeypatch)
    for args in (['replay', bag], ['report', bag, '--out', tmp_path / 'report'],
                 ['sweep', bag, '--grid', 'a=1000,2000', '--out', tmp_path / 'sweep']):
        result = cli_in_process(capfd, *args)
        assert result.returncode == 0, result.stderr[-3000:]
        lines = [line for line in result.stderr.splitlines() if 'no cut' in line]
        assert len(lines) == 1 and lines[0].startswith(f'{bag}{NO_CUT}'), result.stderr
    assert not (tmp_path / 'sweep').exists()          # sweep: every output is a window metric
    assert (tmp_path / 'report' / 'summary.md').is_file()


def _boom(*args, **kwargs):
    raise AssertionError('the work started before --out was checked')


@pytest.mark.parametrize('command, module, function', [
    ('replay', 'replay', 'replay'), ('report', 'report', 'write_report'),
    ('sweep', 'sweep', 'sweep')])
def test_an_existing_out_is_refused_before_any_work(command, module, function, short_run,
                                                    tmp_path, monkeypatch, capsys):
    import importlib
    bag, _ = short_run
    monkeypatch.setattr(importlib.import_module(f'flexjoint_ros.tools.{module}'), function,
                        _boom)
    out = tmp_path / 'taken'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    extra = ['--grid', 'a=1000,2000'] if command == 'sweep' else []
    code = flexjoint_cli.main([command, str(bag), '--out', str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.splitlines() == [f'flexjoint {command}: --out {out} exists' + (
        '; choose another --out' if command == 'replay' else
        f' and is not empty; choose another --out (only the default {bag / command} '
        'is refreshed in place)')]
    assert (out / 'keep.txt').read_text() == 'mine'


def test_the_default_report_directory_is_refreshed(short_run, tmp_path, capsys, monkeypatch):
    bag = tmp_path / 'bag'          # the default --out is inside the bag: not the shared one
    shutil.copytree(short_run[0], bag)
    # the question is the directory, not the figures
    draw_no_report_figures(monkeypatch)
    assert flexjoint_cli.main(['report', str(bag)]) == 0
    summary = bag / 'report' / 'summary.md'
    summary.write_text('stale')
    assert flexjoint_cli.main(['report', str(bag), '--out', str(bag / 'report')]) == 0
    assert summary.read_text() != 'stale'


@pytest.mark.parametrize('command', [['replay', 'BAG', '--json'],
                                     ['paper-table', '--duration', '0.001', '--json']])
def test_a_closed_stdout_ends_a_command_quietly_with_141(short_run, command):
    # `flexjoint replay BAG --json | head -1`: the reader has gone before the output is
    # written (here: before the command starts, so the first write meets EPIPE)
    bag, _ = short_run
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = subprocess.run(
            [sys.executable, '-m', 'flexjoint_ros.tools.cli',
             *[str(bag) if word == 'BAG' else word for word in command]],
            stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=180, cwd=REPO,
            env=env())
    finally:
        os.close(write_end)
    assert result.returncode == flexjoint_cli.EXIT_STDOUT_CLOSED == 141, result.stderr
    for word in ('Broken pipe', 'Traceback', 'Exception ignored'):
        assert word not in result.stderr, result.stderr


def _option_help(command: str, dest: str) -> str:
    """Return the help of one option of a subcommand, as -h prints it (one line)."""
    parser = flexjoint_cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == 'command').choices[command]
    return ' '.join(next(a for a in sub._actions if a.dest == dest).help.split())


@pytest.mark.parametrize('command, dest, takes_model_errors', [
    ('replay', 'p', True), ('paper-table', 'p', True), ('sweep', 'grid', True),
    ('run', 'p', False)])
def test_the_help_of_p_and_grid_names_every_kind_of_name_they_take(command, dest,
                                                                   takes_model_errors):
    from flexjoint_ros.tools.replay import canonical_name, OBSERVER_FIELDS
    text = _option_help(command, dest)
    words = set(re.findall(r'[\w*.<>]+', text))
    for name in OBSERVER_FIELDS:
        shown = 'kalman_*' if name.startswith('kalman_') else \
            '*_bound_*' if '_bound_' in name else name
        assert shown in words, (name, text)
        assert canonical_name(name) == f'observer.{name}'
    assert 'robot.<field>' in text and canonical_name('robot.gear_ratios')
    # sweep names its model_error grid after the tuning names; run's observer node has none
    assert ('model_error.GROUP' in text) == takes_model_errors, text
    assert canonical_name('model_error.stiffness') == 'model_error.stiffness'
