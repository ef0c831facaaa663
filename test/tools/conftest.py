"""Fixtures of the tools tests."""

from cli_helpers import cli_in_process
import pytest


@pytest.fixture
def cli(capfd):
    """
    Return ``cli(*args)``: ``flexjoint <args>`` run in this process, as a CompletedProcess.

    For the tests of a command's one line and exit status (cli_helpers.cli_in_process).
    """
    return lambda *args, timeout=None: cli_in_process(capfd, *args)


@pytest.fixture
def run(capfd):
    """Return ``run(*args)``: ``flexjoint run`` of 0.02 s, in this process."""
    return lambda *args: cli_in_process(capfd, 'run', '--duration', '0.02', '--no-report',
                                        '--timeout', '60', *args)
