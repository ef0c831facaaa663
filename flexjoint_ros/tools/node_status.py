"""
The exit status each node process reports to the runner before its teardown.

A node's teardown can deadlock for ever in Fast DDS 2.14, inside rclpy's call and
holding the GIL (ros/process_end.py, eProsima/Fast-DDS#6502). The runner bounds every
node's end by its grace period, but the recorder's exit is the run's verdict: a recorder
that closed a complete bag and then hung would fail the run after
``RECORDER_AFTER_PLANT_S``. So each node the runner starts gets the write end of a pipe
(its descriptor in ``FLEXJOINT_STATUS_FD``, ros/spin.py) and writes its status there
once its work is done, before it tears down. The runner takes that status as the node's
exit status, and a node that then lingers is ended after the grace like any other.
"""

import os

from ..ros.spin import STATUS_FD_ENV


class NodeStatus:
    """The status pipes of the node processes of one run: a status each, once reported."""

    def __init__(self):
        self._read_fds = {}     # node -> read end, until it gave a status or closed
        self._write_fds = {}    # node -> write end, until the child has it
        self._reported = {}     # node -> the status it reported

    def child(self, name: str, env: dict) -> tuple:
        """
        Return (env, pass_fds) to start node ``name`` with; call ``started`` after.

        The write end goes to the child alone; the read end never blocks the runner.
        """
        read_fd, write_fd = os.pipe()
        os.set_blocking(read_fd, False)
        self._read_fds[name], self._write_fds[name] = read_fd, write_fd
        return {**env, STATUS_FD_ENV: str(write_fd)}, (write_fd,)

    def started(self, name: str) -> None:
        """Close this process's copy of the write end: end of file is then the child's."""
        _close(self._write_fds.pop(name, None))

    def reported(self, name: str):
        """Return the status ``name`` reported, or None (not yet, or it never will)."""
        read_fd = self._read_fds.get(name)
        if read_fd is None:
            return self._reported.get(name)
        try:
            data = os.read(read_fd, 64)
        except BlockingIOError:
            return None
        except OSError:
            data = b''
        try:
            if data:
                self._reported[name] = int(data.split(b'\n', 1)[0])
        except ValueError:      # not a status: the process exit decides
            pass
        # a status, or the end of file of a child that closed it unreported
        _close(self._read_fds.pop(name))
        return self._reported.get(name)

    def codes(self, procs: dict) -> dict:
        """Map each node to its status: reported, else its exit status, else None (running)."""
        out = {}
        for name, proc in procs.items():
            code = self.reported(name)
            out[name] = code if code is not None else proc.poll()
        return out

    def reporters(self) -> set:
        """Return the nodes that have reported a status."""
        return set(self._reported)

    def lingered(self, killed) -> list:
        """Of the nodes ``killed`` after the grace, those that had reported a status."""
        return [name for name in killed if name in self._reported]

    def close(self) -> None:
        """Close every descriptor still open."""
        for fds in (self._read_fds, self._write_fds):
            while fds:
                _close(fds.popitem()[1])


def _close(fd) -> None:
    if fd is None:
        return
    try:
        os.close(fd)
    except OSError:
        pass
