"""
The running graph in the Foxglove app, over its WebSocket protocol (foxglove-sdk).

``flexjoint run --foxglove [PORT]`` starts this beside the graph; ``flexjoint view --live``
attaches it to a graph already running (same domain and middleware settings as a node
started by hand). It subscribes, best effort and off the lockstep like the visualizer,
to the topics config/foxglove_layout.json reads (:data:`LIVE_TOPICS`) and logs each
message's CDR bytes unchanged on a Foxglove channel of the same name, with the ROS 2
message definition as its schema (encoding ``ros2msg``, message encoding ``cdr``): the
same layout works live and on a recorded bag.

Served on 127.0.0.1 by default; on every interface only when asked (``host``), as the
graph's own discovery option does.
"""

import sys

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag.writer import log_time_source, typestore
from ..codec import first_element_stamp_ns, stamp_ns
from ..ros import topics

NODE_NAME = 'foxglove_view'
DEFAULT_PORT = 8765
# what the layout plots and draws, with the per-step forces it compares
LIVE_TOPICS = topics.VISUALIZATION_RECORDED + (
    (topics.PROCESS_WRENCH, topics.WRENCH_TYPE),
    (topics.ESTIMATED_WRENCH, topics.WRENCH_TYPE))
WATCH = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                   history=HistoryPolicy.KEEP_LAST)


def message_definition(msgtype: str) -> bytes:
    """Return the ros2msg text of ``msgtype`` with its dependencies (as MCAP schemas hold it)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text.encode()


def _message_class(msgtype: str):
    import importlib
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class FoxgloveViewNode(Node):
    """Forward :data:`LIVE_TOPICS` to a Foxglove WebSocket server; parameters host, port."""

    NODE_NAME = NODE_NAME

    def __init__(self, **kwargs):
        import foxglove

        super().__init__(NODE_NAME, **kwargs)
        self.exit_code = None
        host = self.declare_parameter('host', '127.0.0.1').value
        port = self.declare_parameter('port', DEFAULT_PORT).value
        self.forwarded = {}
        self._channels = []
        for topic, msgtype in LIVE_TOPICS:
            name = self.resolve_topic_name(topic)
            schema = foxglove.Schema(name=msgtype, encoding='ros2msg',
                                     data=message_definition(msgtype))
            channel = foxglove.Channel(name, schema=schema, message_encoding='cdr')
            self._channels.append(channel)
            read_stamp = (first_element_stamp_ns if log_time_source(msgtype) == 'first_header'
                          else stamp_ns)
            self.create_subscription(_message_class(msgtype), topic,
                                     self._forwarder(name, channel, read_stamp), WATCH,
                                     raw=True)
            self.forwarded[name] = 0
        self.server = foxglove.start_server(name='flexjoint', host=host, port=int(port))
        print(f'flexjoint view: Foxglove WebSocket on ws://{host}:{self.server.port} '
              '(Foxglove: Open connection > Foxglove WebSocket; layout '
              'config/foxglove_layout.json)', file=sys.stderr, flush=True)

    def _forwarder(self, name: str, channel, read_stamp):
        def forward(data) -> None:
            try:
                stamp = read_stamp(data)
            except ValueError:
                return      # not a stamped message: the graph's own readers count those
            channel.log(bytes(data), log_time=stamp)
            self.forwarded[name] += 1
        return forward

    def close(self) -> None:
        self.server.stop()
        for channel in self._channels:
            channel.close()


def main(args=None):
    from ..ros.spin import exit_with
    exit_with(FoxgloveViewNode)


if __name__ == '__main__':
    main()
