"""rclpy, the Fast DDS middleware and std_msgs work in this environment."""

import time
import uuid

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

TIMEOUT_S = 10.0


def test_publish_and_receive_a_string():
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('flexjoint_smoke_' + uuid.uuid4().hex[:8], context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        topic = 'smoke_' + uuid.uuid4().hex
        received = []
        node.create_subscription(String, topic, lambda msg: received.append(msg.data), 10)
        publisher = node.create_publisher(String, topic, 10)

        deadline = time.monotonic() + TIMEOUT_S
        while not received and time.monotonic() < deadline:
            # Publish until discovery has matched the subscriber; spin delivers it.
            publisher.publish(String(data='hello'))
            executor.spin_once(timeout_sec=0.05)

        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        assert received, f'no message on {topic} within {TIMEOUT_S} s'
        assert received[0] == 'hello'
    finally:
        rclpy.try_shutdown(context=context)
