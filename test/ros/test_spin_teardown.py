"""A node process stopped by SIGINT or SIGTERM mid-callback ends cleanly: no FATAL trace."""

import signal
import subprocess
import sys

import pytest
from run_helpers import env, leased_domain_id, REPO

# A node whose timer and subscription publish all the time, as the graph's nodes do mid-run.
# The signal arrives inside a callback that publishes after it, every time: the node sends
# it to itself there (os.kill runs a Python handler before it returns), so the race of a
# signal from outside, which may land between callbacks, is taken out. With rclpy's own
# handlers in place of StopSignals this node leaves a trace on every run.
NODE = """
import os
import sys
from std_msgs.msg import String
from rclpy.node import Node
from flexjoint_ros.ros.spin import main_for

SIGNUM = int(sys.argv[1])


class Busy(Node):
    NODE_NAME = 'busy'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.exit_code = None
        self.pub = self.create_publisher(String, 'busy_chatter', 10)
        self.create_subscription(String, 'busy_chatter', self.on_message, 10)
        self.create_timer(0.0005, self.on_timer)
        self.received = 0

    def on_timer(self):
        for _ in range(20):
            self.pub.publish(String(data='x' * 100))

    def on_message(self, msg):
        self.received += 1
        if self.received == 100:   # both callbacks busy by now
            print('signalling', flush=True)
            os.kill(os.getpid(), SIGNUM)
        self.pub.publish(String(data='y'))


sys.exit(main_for(Busy, sys.argv[:1]))
"""

NOISE = ('Traceback', 'FATAL', 'context is invalid', 'Error occurred at')


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_node_stopped_while_its_callbacks_publish_leaves_no_trace(signum):
    proc = subprocess.Popen([sys.executable, '-c', NODE, str(int(signum))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, env=env(ROS_DOMAIN_ID=str(leased_domain_id())))
    out, stderr = proc.communicate(timeout=20)
    assert out.strip() == 'signalling', out
    assert proc.returncode == 0, stderr
    noise = [word for word in NOISE if word in stderr]
    assert not noise, stderr[-3000:]
