"""
The gateway's two halves and what may cross between them (nodes/gateway.py).

The lockstep graph stays on a private, loopback-only DDS domain; a cell network sees one
participant that only publishes. A DDS participant lives on one domain and takes its
transports from the process's one Fast DDS profile, so the gateway is two processes: the
private half (a node of the graph, loopback profile) and the network half (subnet
profile, the cell's domain), joined by a Unix ``SOCK_SEQPACKET`` socket pair. Every
record is one datagram: a kind byte, then

- ``D``: a topic index (one byte) and the message's CDR bytes, as published in the
  graph (private half to network half);
- ``S``: JSON ``{topic: matched subscriber count}`` of the network half's writers
  (network half to private half).

Nothing of rclpy here: the table of exposable outputs, the record layout and the bounded
queue are pure, so that tests need no graph.
"""

from collections import deque
import json
import socket

from . import topics

# the gateway's node name, on both domains
NODE_NAME = 'flexjoint_gateway'
# Outputs the gateway may expose: relative name (or /diagnostics, absolute) -> type and
# the QoS of the graph's own writer, which the network half's writer repeats.
OUTPUTS = {
    topics.ESTIMATED_WRENCH: ('geometry_msgs/msg/WrenchStamped', 'deep'),
    topics.OBSERVER_JOINT_STATES: ('sensor_msgs/msg/JointState', 'deep'),
    topics.DIAGNOSTICS: ('diagnostic_msgs/msg/DiagnosticArray', 'diagnostics'),
    topics.VISUALIZATION_MARKERS: ('visualization_msgs/msg/MarkerArray', 'deep'),
    topics.VISUALIZATION_TOOL_POSE: ('geometry_msgs/msg/PoseStamped', 'deep'),
    topics.VISUALIZATION_TOOL_ERROR: ('geometry_msgs/msg/Vector3Stamped', 'deep'),
    topics.VISUALIZATION_Q_ERROR: ('sensor_msgs/msg/JointState', 'deep'),
}
DEFAULT_EXPOSED = (topics.ESTIMATED_WRENCH,)
VISUALIZER_OUTPUTS = tuple(name for name, _ in topics.VISUALIZATION_RECORDED)
# one message per control step: a stamp gap on these is a sample lost before the gateway
PER_STEP_OUTPUTS = (topics.ESTIMATED_WRENCH, topics.OBSERVER_JOINT_STATES)

DATA = b'D'
STATUS = b'S'
# The socket's send buffer (1 MiB, the kernel doubles it): a MarkerArray of
# the default 2000 trace points is about 50 kB. A bigger message is dropped and counted.
SOCKET_BUFFER_BYTES = 1024 * 1024
# The private half's queue in front of the socket: 5 s of sim time of two per-step
# topics, and a bound in bytes. Beyond it a message is dropped and counted, never waited
# for: the gateway must not hold the graph's writers back.
QUEUE_FRAMES = 100_000
QUEUE_BYTES = 64 * 1024 * 1024

# drop categories of the gateway (its /diagnostics keys, `dropped[<topic>] <category>`)
QUEUE_FULL = 'network_queue_full'   # the network half is behind by more than the queue
TOO_LARGE = 'too_large'             # a message larger than the socket's buffer
LOST = 'lost'                       # a per-step stamp skipped: lost before the gateway


def exposed_topics(names, visualizer: bool = True) -> tuple:
    """
    Return the outputs to expose: the default's, then ``names`` (with or without '/').

    ValueError, naming the topic and the choices, for anything that is not an output of
    the graph (a lockstep topic, a control topic, a typo), or a visualization topic in a
    run without the visualizer.
    """
    chosen = list(DEFAULT_EXPOSED)
    for name in names or ():
        text = str(name).strip()
        key = text.lstrip('/')
        key = topics.DIAGNOSTICS if '/' + key == topics.DIAGNOSTICS else key
        if key not in OUTPUTS:
            raise ValueError(
                f'{text}: not an output of the graph; the gateway exposes only '
                + ', '.join('/' + n.lstrip('/') for n in OUTPUTS))
        if key in VISUALIZER_OUTPUTS and not visualizer:
            raise ValueError(f'{text}: this run has no visualizer (--no-visualizer)')
        if key not in chosen:
            chosen.append(key)
    return tuple(chosen)


def socket_pair() -> tuple:
    """Return (private end, network end): a Unix SOCK_SEQPACKET pair, one record a message."""
    private, network = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    for end in (private, network):
        end.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_BUFFER_BYTES)
    private.setblocking(False)
    return private, network


def data_record(index: int, payload: bytes) -> bytes:
    return DATA + bytes((index,)) + payload


def status_record(counts: dict) -> bytes:
    return STATUS + json.dumps(counts, sort_keys=True).encode()


def parse_record(record: bytes) -> tuple:
    """Return ('data', index, payload) or ('status', counts); ValueError if neither."""
    kind = record[:1]
    if kind == DATA and len(record) >= 2:
        return 'data', record[1], record[2:]
    if kind == STATUS:
        return 'status', json.loads(record[1:].decode())
    raise ValueError(f'gateway record of unknown kind {kind!r}')


class BoundedQueue:
    """
    Records waiting for the socket, bounded in count and bytes; never blocks.

    ``put`` returns False (the caller counts a drop) when the record does not fit;
    ``flush(send)`` sends from the front until ``send`` raises BlockingIOError.
    """

    def __init__(self, max_frames: int = QUEUE_FRAMES, max_bytes: int = QUEUE_BYTES):
        self.max_frames = int(max_frames)
        self.max_bytes = int(max_bytes)
        self._items = deque()
        self.bytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def put(self, record: bytes) -> bool:
        if len(self._items) >= self.max_frames or self.bytes + len(record) > self.max_bytes:
            return False
        self._items.append(record)
        self.bytes += len(record)
        return True

    def flush(self, send) -> int:
        """Send what the socket takes now; return how many records went."""
        sent = 0
        items = self._items
        while items:
            try:
                send(items[0])
            except BlockingIOError:
                break
            self.bytes -= len(items.popleft())
            sent += 1
        return sent
