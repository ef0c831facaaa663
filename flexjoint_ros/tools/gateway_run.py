"""
``flexjoint run --discovery subnet``: the graph private, the gateway on the network.

The graph runs as by default, loopback only on a private domain of its own; the cell
network (``--domain-id``, ``--peer``) gets only the gateway's network half
(nodes/gateway.py), which republishes the outputs of ``--expose``. This module is the
runner's side of it: the plan, the parameter overrides it adds (the gateway among the
graph's subscribers and the plant's ``wait_for_nodes``), the gateway's process, and the
network count that ``--wait-subscribers`` waits for, read from the gateway's status on
the private /diagnostics.
"""

from ..ros import gateway_link as link, topics

GATEWAY = link.NODE_NAME

# the gateway's niceness: it is off the lockstep like the visualizer, but on the cell's
# path, so it yields less
GATEWAY_NICENESS = 5


class GatewayPlan:
    """What the gateway of a run exposes, where, and for how many cell subscribers."""

    def __init__(self, expose, peers=(), wait_subscribers: int = 0, visualizer: bool = True,
                 namespace: str = topics.ROOT):
        """ValueError for an ``expose`` that is not an output (before any domain is leased)."""
        try:
            self.exposed = link.exposed_topics(expose, visualizer)
        except ValueError as error:
            raise ValueError(f'--expose {error}') from None
        # the cell's domain, set once the runner holds it
        self.network_domain = None
        self.peers = tuple(str(p) for p in peers)
        self.wait_subscribers = int(wait_subscribers or 0)
        self.namespace = topics.namespace(namespace)

    def apply(self, overrides: dict, default_nodes) -> None:
        """Add the gateway to the runner's overrides: its section, its readers, its flag."""
        observer = overrides.setdefault('observer', {})
        observer['expected_subscribers'] = _bump(observer.get('expected_subscribers', []),
                                                 self.exposed)
        visualizer = overrides.get('visualizer')
        if visualizer is not None:
            visualizer['expected_subscribers'] = _bump(visualizer['expected_subscribers'],
                                                       self.exposed)
        plant = overrides.setdefault('plant_simulator', {})
        plant['wait_for_nodes'] = list(plant.get('wait_for_nodes', default_nodes)) + [GATEWAY]
        overrides[GATEWAY] = {'expose': list(self.exposed),
                              'network_domain_id': self.network_domain,
                              'network_subscribers': self.wait_subscribers}
        if self.peers:
            # only then: rcl cannot type an empty list in a parameter file
            overrides[GATEWAY]['network_peers'] = list(self.peers)

    def describe(self, private_domain: int) -> str:
        return (f'flexjoint run: gateway: the graph on private domain {private_domain} '
                f'(this host only); on the network, ROS_DOMAIN_ID={self.network_domain}'
                + (f', static peers {";".join(self.peers)}' if self.peers else '')
                + ': ' + ', '.join(topics.resolve(self.namespace, n) for n in self.exposed)
                + ' (read-only)')


def _bump(entries, exposed) -> list:
    """Return ``topic=count`` entries with one subscriber more on each exposed topic."""
    counts = dict(entry.split('=', 1) for entry in entries)
    for name in exposed:
        if name in counts:
            counts[name] = str(int(counts[name]) + 1)
    return [f'{name}={count}' for name, count in counts.items()]


class NetworkCount:
    """
    The gateway's network-side subscribers of estimated_wrench, from its /diagnostics.

    The runner's own node is on the private domain: it cannot see the network, so the
    gateway says what its network half has matched (``network_subscribers[<topic>]``).
    """

    def __init__(self, node, namespace: str = topics.ROOT):
        from diagnostic_msgs.msg import DiagnosticArray

        from ..ros import qos
        ns = topics.namespace(namespace)
        self.status_name = 'flexjoint_ros' + topics.resolve(ns, GATEWAY)
        self.key = f'network_subscribers[{topics.resolve(ns, topics.ESTIMATED_WRENCH)}]'
        self.count = 0
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_status,
                                 qos.DIAGNOSTICS)

    def _on_status(self, msg) -> None:
        for status in msg.status:
            if status.name == self.status_name:
                for value in status.values:
                    if value.key == self.key:
                        self.count = int(value.value)

    def __call__(self) -> int:
        return self.count

