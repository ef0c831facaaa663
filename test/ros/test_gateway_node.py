"""
The gateway drops and counts when its network half is behind; it never waits for it.

In-process: the gateway's private half on the test's context, its network half a real
process on a leased domain, stopped (SIGSTOP) as a network half starved of CPU or stuck
on its network would be. Every estimate the probe publishes is taken at once by the
private half's reader and either queued for the network half or dropped and counted under
``network_queue_full``: none is left waiting in the graph's writer. A skipped stamp counts
as ``lost``.
"""

import os
import signal

from conftest import spin_until
from geometry_msgs.msg import WrenchStamped
from run_helpers import leased_domain_id

from flexjoint_ros.nodes.gateway import GatewayNode
from flexjoint_ros.ros import gateway_link as link, topics

STEP_NS = 100_000
MAX_MESSAGES = 100_000
QUEUE = 20
DROPS = 100
BURST = 500


def wrench(stamp_ns: int) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.header.frame_id = topics.TOOL_FRAME
    return msg


def test_a_stopped_network_half_costs_counted_drops_not_a_wait(make_node, probe, executor):
    gateway = make_node(GatewayNode, f'network_domain_id:={leased_domain_id()}',
                        f'network_queue_messages:={QUEUE}')
    try:
        # the network half is up once it reported its writers' counts
        assert spin_until(executor, lambda: gateway.network_counts, 30.0)
        pub = probe.publisher(WrenchStamped, topics.ESTIMATED_WRENCH)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1, 10.0)
        os.kill(gateway.half.pid, signal.SIGSTOP)
        try:
            name = '/' + topics.ESTIMATED_WRENCH

            def full() -> int:
                return gateway.drops.counts.get((name, link.QUEUE_FULL), 0)
            def taken():
                return gateway.forwarded[topics.ESTIMATED_WRENCH] + full()
            # the socket takes what its buffer holds, then the queue its QUEUE, then drops;
            # in bursts the reader's history holds, each taken before the next
            published = 0
            for start in range(0, MAX_MESSAGES, BURST):
                for k in range(start, start + BURST):
                    if k != 100:        # one step the graph's writer "lost"
                        pub.publish(wrench(k * STEP_NS))
                        published += 1
                assert spin_until(executor, lambda: taken() == published, 30.0), taken()
                if full() >= DROPS:
                    break
            assert full() >= DROPS
            assert gateway.drops.counts[(name, link.LOST)] == 1
            assert len(gateway.queue) == QUEUE      # full, and no more than that
        finally:
            os.kill(gateway.half.pid, signal.SIGCONT)
        summary = gateway.summary()
        dropped = gateway.drops.total
        assert summary.startswith(f'gateway: {name} {published - dropped + 1} forwarded, '
                                  f'{dropped} dropped, '), summary
    finally:
        gateway.close()
    assert gateway.half.returncode == 0
