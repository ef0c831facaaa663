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
