"""A node process stopped by SIGINT or SIGTERM mid-callback ends cleanly: no FATAL trace."""

import signal
import subprocess
import sys
import time

import pytest
from run_helpers import env, leased_domain_id, REPO

# A node whose timer and subscription publish all the time, as the graph's nodes do mid-run,
# so that the signal arrives while a callback is about to publish.
NODE = """
import sys
from std_msgs.msg import String
from rclpy.node import Node
from flexjoint_ros.ros.spin import main_for


class Busy(Node):
    NODE_NAME = 'busy'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.exit_code = None
        self.pub = self.create_publisher(String, 'busy_chatter', 10)
        self.create_subscription(String, 'busy_chatter', self.on_message, 10)
        self.create_timer(0.0005, self.on_timer)
        self.ticks = 0

    def on_timer(self):
        self.ticks += 1
        if self.ticks == 1:
            print('busy', flush=True)
        for _ in range(20):
            self.pub.publish(String(data='x' * 100))

    def on_message(self, msg):
        self.pub.publish(String(data='y'))


sys.exit(main_for(Busy))
"""

NOISE = ('Traceback', 'FATAL', 'context is invalid', 'Error occurred at')


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_node_stopped_while_its_callbacks_publish_leaves_no_trace(signum):
    for _ in range(3):   # the race is likely, not certain: three chances to lose it
        proc = subprocess.Popen([sys.executable, '-c', NODE], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=REPO,
                                env=env(ROS_DOMAIN_ID=str(leased_domain_id())))
        assert proc.stdout.readline().strip() == 'busy'
        time.sleep(0.3)   # callbacks busy by now
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=20)
        assert proc.returncode == 0, stderr
        noise = [word for word in NOISE if word in stderr]
        assert not noise, stderr[-3000:]
