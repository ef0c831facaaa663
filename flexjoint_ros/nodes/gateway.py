"""
flexjoint_gateway: the graph's outputs on the cell network, read-only.

With ``flexjoint run --discovery subnet`` the lockstep graph, its parameter services and
control topics stay on a private loopback-only domain, as by default; this node is the
one thing of the run on the network. It is two processes (ros/gateway_link.py says
why): this one, a node of the private domain, subscribes to the outputs in ``expose``
(``estimated_wrench`` by default; ``observer/joint_states``, ``/diagnostics`` and the
visualization topics on request: anything else is refused at start, exit 2) and hands
each message's bytes, unchanged, to the network half (nodes/gateway_network.py), which
republishes them on domain ``network_domain_id`` with the graph's names, types and QoS,
and has no subscription, no parameter service and no other service.

It never holds the graph back: a message the network half has not taken waits in a
bounded queue, and beyond it is dropped and counted (``dropped[<topic>]
network_queue_full`` on the private /diagnostics, with ``forwarded[<topic>]`` and
``network_subscribers[<topic>]``; the node's last line says the totals). It is ready
(``flexjoint/ready``) once its readers have matched the graph's writers and
``network_subscribers`` subscribers of estimated_wrench have matched on the network, so
that ``flexjoint run --wait-subscribers N`` holds step 0 for N cell controllers.
"""

import importlib
import json
import os
import socket
import subprocess
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..codec import stamp_ns as wire_stamp_ns
from ..ros import gateway_link as link, lockstep, qos, topics
from ..ros.parameters import declare, ParameterError
from ..ros.spin import exit_with
from ..ros.transport import graph_environment
from .base import GraphNode

NODE_NAME = link.NODE_NAME
# the queue is flushed at every message; the timer drains it when none comes
FLUSH_PERIOD_S = 0.02
# the longest the node waits at its end for the network half to publish what is queued
# and for the cell's readers to acknowledge it (inside the runner's 5 s grace)
CLOSE_TIMEOUT_S = 4.0
# the private readers: as deep as the graph's own off-critical-path readers
DIAGNOSTICS_READER = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST)


def message_class(type_name: str):
    """Return the message class of ``pkg/msg/Name``."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def writer_qos(kind: str) -> QoSProfile:
    """Return the QoS of the graph's own writer of an output (ros/qos.py), for the network."""
    return qos.DEEP if kind == 'deep' else qos.DIAGNOSTICS


class _NetworkCount:
    """The network half's matched count of one topic, as lockstep.Readiness asks for it."""

    def __init__(self, counts: dict, topic: str):
        self._counts, self._topic = counts, topic

    def get_subscription_count(self) -> int:
        return int(self._counts.get(self._topic, 0))


class GatewayNode(GraphNode):
    NODE_NAME = NODE_NAME

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        names = declare(self, 'expose', list(link.DEFAULT_EXPOSED),
                        'outputs republished on the network (estimated_wrench always; '
                        'observer/joint_states, /diagnostics, visualization/*)',
                        read_only=True)
        try:
            self.exposed = link.exposed_topics(names)
        except ValueError as error:
            raise ParameterError(f"parameter 'expose': {error}") from None
        self.network_domain = declare(self, 'network_domain_id', -1,
                                      'ROS_DOMAIN_ID of the cell network (0-232, not this '
                                      "node's own)", read_only=True)
        own = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
        if not 0 <= self.network_domain <= 232 or self.network_domain == own:
            raise ParameterError(
                f"parameter 'network_domain_id': a DDS domain 0-232 other than this node's "
                f'own ({own}), got {self.network_domain}')
        peers = declare(self, 'network_peers', [], 'static unicast peers on the network '
                        '(ROS_STATIC_PEERS of the network half)', read_only=True)
        self.wanted_subscribers = declare(
            self, 'network_subscribers', 0, 'ready only once this many subscribers of '
            'estimated_wrench have matched on the network', read_only=True)
        if self.wanted_subscribers < 0:
            raise ParameterError("parameter 'network_subscribers': must be >= 0, "
                                 f'got {self.wanted_subscribers}')
        queue_messages = declare(
            self, 'network_queue_messages', link.QUEUE_FRAMES, 'messages the private half '
            'holds for a network half that is behind, beyond which it drops and counts',
            read_only=True)
        if queue_messages < 1:
            raise ParameterError("parameter 'network_queue_messages': must be >= 1, "
                                 f'got {queue_messages}')
        self.network_counts = {}
        self.forwarded = {name: 0 for name in self.exposed}
        self.last_stamp = {}
        self.drops.extra = self._diagnostic_values
        self.queue = link.BoundedQueue(max_frames=queue_messages)
        self.sock, far_end = link.socket_pair()
        self.half = self._start_network_half(far_end, peers)
        subs = {}
        for index, name in enumerate(self.exposed):
            type_name, _ = link.OUTPUTS[name]
            reader = DIAGNOSTICS_READER if name == topics.DIAGNOSTICS else qos.DEEP
            subs[name] = self.create_subscription(message_class(type_name), name,
                                                  self._reader(index, name), reader, raw=True)
        self.readiness = lockstep.Readiness(
            self, {topics.ESTIMATED_WRENCH: (_NetworkCount(
                self.network_counts, topics.resolve(self.get_namespace(),
                                                    topics.ESTIMATED_WRENCH)),
                self.wanted_subscribers)}, subs)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(FLUSH_PERIOD_S, self._flush, clock=self._steady)

    def _start_network_half(self, far_end, peers):
        env = graph_environment(domain_id=self.network_domain, discovery='subnet',
                                peers=tuple(peers))
        config = {'fd': far_end.fileno(), 'namespace': self.get_namespace(),
                  'topics': [[name, *link.OUTPUTS[name]] for name in self.exposed]}
        proc = subprocess.Popen(
            [sys.executable, '-m', 'flexjoint_ros.nodes.gateway_network', json.dumps(config)],
            env=env, pass_fds=(far_end.fileno(),))
        far_end.close()
        return proc

    def _reader(self, index: int, name: str):
        per_step = name in link.PER_STEP_OUTPUTS
        resolved = name if name.startswith('/') else topics.resolve(self.get_namespace(), name)

        def on_message(data) -> None:
            if per_step:
                self._count_gap(resolved, name, data)
            record = link.data_record(index, bytes(data))
            if len(record) > link.SOCKET_BUFFER_BYTES:
                self.drops.drop(resolved, link.TOO_LARGE, f'{len(record)} bytes')
            elif not self.queue.put(record):
                self.drops.drop(resolved, link.QUEUE_FULL,
                                f'{len(self.queue)} messages wait for the network half')
            else:
                self.forwarded[name] += 1
            self._flush()
        return on_message

    def _count_gap(self, resolved: str, name: str, data) -> None:
        # the graph publishes stamps 0, dt, 2 dt, ...: a skipped one never reached us
        try:
            stamp = wire_stamp_ns(data)
        except ValueError:
            return      # forwarded as it came: the gateway judges no content
        last = self.last_stamp.get(name)
        if last is not None and stamp > last + self.dt_ns:
            for _ in range((stamp - last) // self.dt_ns - 1):
                self.drops.drop(resolved, link.LOST, f'stamp {last + self.dt_ns} ns')
        if last is None or stamp > last:
            self.last_stamp[name] = stamp

    def _diagnostic_values(self) -> dict:
        """Return the gateway's own counts for /diagnostics, beside its drops."""
        ns = self.get_namespace()
        out = {f'forwarded[{topics.resolve(ns, n)}]': c for n, c in self.forwarded.items()}
        out.update({f'network_subscribers[{t}]': c for t, c in self.network_counts.items()})
        out['network_queue'] = len(self.queue)
        return out

    def _flush(self) -> None:
        try:
            self.queue.flush(self.sock.send)
            self._take_status()
        except OSError:
            pass        # the network half is gone: said below, once
        if self.half.poll() is not None and self.exit_code is None:
            self.get_logger().fatal(f'the network half exited with status '
                                    f'{self.half.returncode}')
            self.finish(1)

    def _take_status(self) -> None:
        while True:
            try:
                record = self.sock.recv(1 << 16, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return
            if not record:
                return
            parsed = link.parse_record(record)
            if parsed[0] == 'status' and parsed[1] != self.network_counts:
                self.network_counts.update(parsed[1])
                self.drops.publish()      # the runner's --wait-subscribers reads it here

    def summary(self) -> str:
        """One line: per topic forwarded, dropped, and the network subscribers."""
        dropped = self.drops.by_topic()
        parts = []
        for name in self.exposed:
            resolved = name if name.startswith('/') else topics.resolve(self.get_namespace(),
                                                                         name)
            lost = sum(dropped.get(resolved, {}).values())
            parts.append(f'{resolved} {self.forwarded[name]} forwarded, {lost} dropped, '
                         f'{self.network_counts.get(resolved, 0)} network subscribers')
        return 'gateway: ' + '; '.join(parts)

    def close(self) -> None:
        """Hand the network half what is queued, let it publish and leave; say the totals."""
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        self.sock.setblocking(True)
        self.sock.settimeout(max(0.1, deadline - time.monotonic()))
        try:
            self.queue.flush(self.sock.send)
        except OSError:
            pass
        self._take_status_blocking(deadline)
        try:
            self.sock.shutdown(2)
        except OSError:
            pass
        try:
            self.half.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.half.kill()
            self.half.wait()
        self.drops.publish()
        self.get_logger().info(self.summary())

    def _take_status_blocking(self, deadline: float) -> None:
        # the network half's last counts come with its goodbye: one more status record
        try:
            self.sock.shutdown(1)       # no more data: the half publishes the rest and ends
            while time.monotonic() < deadline:
                self.sock.settimeout(max(0.05, deadline - time.monotonic()))
                record = self.sock.recv(1 << 16)
                if not record:
                    return
                parsed = link.parse_record(record)
                if parsed[0] == 'status':
                    self.network_counts.update(parsed[1])
        except OSError:
            return


def main(args=None):
    exit_with(GatewayNode)


if __name__ == '__main__':
    main()
