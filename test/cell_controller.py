"""
A cell controller: a plain rclpy subscriber of ``/estimated_wrench``, nothing of flexjoint_ros.

Run as ``python cell_controller.py WANT LISTEN_S`` with a ROS install's middleware
settings (the tests take the graph's profile out of its environment). It prints
``subscribed`` once its subscription exists, listens until it has WANT samples or
LISTEN_S seconds have passed, then prints one line read by :func:`report`::

    received <count> in_order <bool> first <ns> last <ns> evenly <bool>

(``evenly``: consecutive stamps one 0.1 ms step apart; first and last -1 if none came.)
"""

import sys
import time

SCRIPT = __file__                # what a test runs
STEP_NS = 100_000


def report(out: str) -> dict:
    """Return {'received': int, 'in_order': bool, 'first': int, 'last': int, 'evenly': bool}."""
    words = out.split()
    assert 'received' in words, out
    i = words.index('received')
    values = dict(zip(words[i::2], words[i + 1::2]))
    return {'received': int(values['received']), 'in_order': values['in_order'] == 'True',
            'first': int(values['first']), 'last': int(values['last']),
            'evenly': values['evenly'] == 'True'}


def main(want: int, listen_s: float) -> None:
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('cell_controller')
    stamps = []
    qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)

    def on_estimate(msg):
        # a resent step repeats its estimate, byte for byte: a cell controller keys on the stamp
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if not stamps or stamp > stamps[-1]:
            stamps.append(stamp)
    node.create_subscription(WrenchStamped, '/estimated_wrench', on_estimate, qos)
    print('subscribed', flush=True)
    deadline = time.monotonic() + listen_s
    while rclpy.ok() and time.monotonic() < deadline and len(stamps) < want:
        rclpy.spin_once(node, timeout_sec=0.05)
    print('received', len(stamps), 'in_order', stamps == sorted(set(stamps)),
          'first', stamps[0] if stamps else -1, 'last', stamps[-1] if stamps else -1,
          'evenly', all(b - a == STEP_NS for a, b in zip(stamps, stamps[1:])), flush=True)


if __name__ == '__main__':
    main(int(sys.argv[1]), float(sys.argv[2]))
