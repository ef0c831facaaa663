"""How a run of the graph fails: the errors of ``flexjoint run`` and their exit status."""

import signal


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
