"""
The live view: a Foxglove WebSocket client subscribes and receives the visualizer's markers.

Real rclpy (a private context), the real foxglove-sdk server on an ephemeral loopback
port, and an independent WebSocket client (the ``websockets`` package) speaking the
Foxglove protocol (``foxglove.sdk.v1``: advertise, subscribe, binary message data).
The bytes that arrive must deserialize, with rclpy, to the MarkerArray that was published.
"""

import json
import struct
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.serialization import deserialize_message, serialize_message
from run_helpers import leased_domain_id
from visualization_msgs.msg import MarkerArray
from websockets.sync.client import connect

from flexjoint_ros.core import scene
from flexjoint_ros.core.robot import RobotModel, RobotParams
from flexjoint_ros.core.trajectory import LinePath
from flexjoint_ros.ros import markers, qos, topics
from flexjoint_ros.ros.spin import make_executor
from flexjoint_ros.tools.live_view import FoxgloveViewNode, LIVE_TOPICS

SUBPROTOCOL = 'foxglove.sdk.v1'   # foxglove-sdk 0.30's name of the Foxglove WebSocket protocol
MESSAGE_DATA = 0x01


def _frame(stamp_ns: int) -> MarkerArray:
    model = RobotModel(RobotParams())
    frame = {'q': ((0.3, 1.2), (0, 0), (0, 0)), 'q_estimated': ((0.3, 1.2), (0, 0), (0, 0)),
             'force': (10.0, 60.0), 'force_estimated': (9.0, 58.0)}
    static = {'outlines': (), 'path': scene.path_line(LinePath())}
    return markers.scene_markers(stamp_ns, model, scene.SceneParams(), frame, [(0.4, 0.1)],
                                 static)


def _until(condition, executor, what: str, limit_s: float = 60.0):
    """Spin until ``condition()``; the limit only ends a hung test, it decides nothing."""
    end = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > end:
            pytest.fail(f'no {what} within {limit_s:g} s')
        executor.spin_once(timeout_sec=0.05)


def test_a_foxglove_client_receives_the_markers_as_published():
    context = Context()
    # a domain of its own: another test's node on the default domain must not reach it
    rclpy.init(context=context, domain_id=leased_domain_id())
    try:
        view = FoxgloveViewNode(context=context, cli_args=['--ros-args', '-p', 'port:=0'])
        source = rclpy.create_node('marker_source', context=context)
        pub = source.create_publisher(MarkerArray, topics.VISUALIZATION_MARKERS, qos.DEEP)
        executor = make_executor(context)
        executor.add_node(view)
        executor.add_node(source)
        with connect(f'ws://127.0.0.1:{view.server.port}', subprotocols=[SUBPROTOCOL],
                     open_timeout=30) as ws:
            channels = {}
            while '/' + topics.VISUALIZATION_MARKERS not in channels:
                msg = json.loads(ws.recv(timeout=30))
                if msg['op'] == 'advertise':
                    channels.update({c['topic']: c for c in msg['channels']})
            assert set(channels) == {'/' + name for name, _ in LIVE_TOPICS}
            marker_channel = channels['/' + topics.VISUALIZATION_MARKERS]
            assert marker_channel['encoding'] == 'cdr'
            assert marker_channel['schemaEncoding'] == 'ros2msg'
            assert marker_channel['schemaName'] == 'visualization_msgs/msg/MarkerArray'
            assert 'MSG: visualization_msgs/Marker' in marker_channel['schema']
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': 7, 'channelId': marker_channel['id']}]}))
            _until(lambda: pub.get_subscription_count() > 0, executor, 'matched view')
            sent = _frame(40_000_000)
            received = None
            end = time.monotonic() + 60.0
            while received is None:
                assert time.monotonic() < end, 'no marker message reached the client'
                pub.publish(sent)
                for _ in range(10):
                    executor.spin_once(timeout_sec=0.02)
                try:
                    data = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(data, bytes) and data[0] == MESSAGE_DATA:
                    received = data
            sub_id, log_time = struct.unpack_from('<IQ', received, 1)
            assert sub_id == 7 and log_time == 40_000_000
            # what was published, as rclpy reads it back, compared field by field: the
            # CDR padding between fields is whatever the serializer's buffer held (0x7f
            # and 0x8f seen), in the wire bytes and in any re-serialization alike; the
            # colours are float32 on the wire, so the reference goes through it too
            decoded = deserialize_message(received[13:], MarkerArray)
            assert decoded == deserialize_message(serialize_message(sent), MarkerArray)
            assert [m.ns for m in decoded.markers] == [m.ns for m in sent.markers]
        view.close()
    finally:
        rclpy.try_shutdown(context=context)
