"""
The end of a ``flexjoint`` process that leaves its own DDS participant to the exit.

Fast DDS 2.14 (the PyPI wheels) can deadlock for ever in a participant: a receive thread
that removes a remote writer (its node left) holds the discovery (PDP) mutex and waits
for the participant's event thread, while the event thread, checking a remote
participant's lease, waits for that mutex (eProsima/Fast-DDS#6502, open). From then on,
destroying an entity with a timer (a writer, a reader, the participant itself) waits for
the dead event thread inside rclpy's call, which holds the GIL: no Python thread, signal
handler or timeout of the process runs again. The runner's participant only watched the
run, and it outlives every peer, so it is the one that takes all their goodbyes while it
would tear down: host a's runner of a TLS split graph hung so in 1 of 82 loaded runs of
the test (gdb: docs/decisions.md). So the runner never tears it down: it leaves the
participant here, and ``flexjoint`` ends with ``os._exit`` once its output is flushed.
The kernel closes its sockets; its peers drop it at its lease, as after any exit.
"""

import os
import sys

# the entities left to the exit: kept referenced, or the collector would destroy them
_LEFT = []


def leave(*entities) -> None:
    """Keep ``entities`` (a context, its executor, its node) alive until the process ends."""
    _LEFT.append(entities)


def left() -> bool:
    """Return whether a participant was left to the end of the process."""
    return bool(_LEFT)


def end_process(status: int) -> None:
    """
    End the process with ``status``; never returns.

    ``sys.exit`` if nothing was left, else ``os._exit`` after flushing stdout and
    stderr: the interpreter's own exit would destroy the participant after all.
    """
    if not _LEFT:
        sys.exit(status)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a reader that left: nothing more to tell it
            pass
    os._exit(status)
