"""
The network half of flexjoint_gateway: publishers only, on the cell's domain.

Started by the private half (nodes/gateway.py) with the subnet middleware settings and
the cell's ``ROS_DOMAIN_ID`` (ros/transport.py), and one end of their socket pair
(ros/gateway_link.py). It creates one writer per exposed output, with the graph's name,
type and QoS, publishes each record's bytes as they were published in the graph, and
reports its writers' matched subscriber counts back. Its node has no subscription, no
parameter service, no type-description service and no /rosout: an outsider on the
network discovers its writers and nothing else, and can send it nothing it would read.

It ignores SIGINT and SIGTERM (the runner signals the whole process group): it ends when
the private half closes the socket, after it published what was queued and its cell
readers acknowledged it (bounded), so that the last estimates reach the cell.
"""

import json
import select
import signal
import socket
import sys
import time

# the longest wait for the cell's readers to acknowledge the last samples at the end
ACK_TIMEOUT_S = 2.0
STATUS_PERIOD_S = 0.05


def main(argv=None) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    config = json.loads((argv or sys.argv)[1])
    import rclpy
    from rclpy.duration import Duration
    from rclpy.parameter import Parameter

    from ..ros import gateway_link as link
    from .gateway import message_class, NODE_NAME, writer_qos

    sock = socket.socket(fileno=config['fd'])
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(
        NODE_NAME, namespace=config['namespace'], start_parameter_services=False,
        enable_rosout=False,
        parameter_overrides=[Parameter('start_type_description_service', value=False)])
    writers = [node.create_publisher(message_class(type_name), name, writer_qos(kind))
               for name, type_name, kind in config['topics']]
    buffer = bytearray(link.SOCKET_BUFFER_BYTES + 2)
    last_counts, last_sent = None, 0.0

    def report(force: bool = False) -> None:
        nonlocal last_counts, last_sent
        counts = {w.topic_name: w.get_subscription_count() for w in writers}
        now = time.monotonic()
        if force or counts != last_counts or now - last_sent > 1.0:
            try:
                sock.send(link.status_record(counts))
            except OSError:
                pass
            last_counts, last_sent = counts, now

    try:
        while True:
            ready, _, _ = select.select([sock], [], [], STATUS_PERIOD_S)
            report()
            if not ready:
                continue
            size = sock.recv_into(buffer)
            if size == 0:
                break       # the private half is done: publish nothing more
            kind, *rest = link.parse_record(bytes(buffer[:size]))
            if kind == 'data':
                index, payload = rest
                writers[index].publish(payload)
    except OSError:
        pass
    finally:
        for writer in writers:
            writer.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S / max(1, len(writers))))
        report(force=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
