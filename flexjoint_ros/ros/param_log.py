"""
Runtime parameter changes on ``flexjoint/parameter_changes``, so the bag holds them.

/parameter_events is no record of a retune: it carries wall-clock stamps (the
nodes run without use_sim_time) and does not say from which control step the
new values apply. Each node instead publishes, when ``RuntimeUpdates`` has
applied a change, one std_msgs/String of YAML (docs/interfaces.md)::

    {node: observer, applies_from_stamp_ns: 1500000, parameters: {observer.a: 1500.0}}

``applies_from_stamp_ns`` is the stamp of the first step the node computes with
the new values (null: before its first step), which only the node knows: the
observer may lag the plant by many steps.
"""

import array

from std_msgs.msg import String
import yaml

from . import qos, run_key, topics


def plain(value):
    """Return a parameter value as YAML can write it (rclpy gives arrays as array.array)."""
    if isinstance(value, (list, tuple, array.array)):
        return [plain(v) for v in value]
    return value


def change_yaml(node_name: str, applies_from_stamp_ns, parameters: dict) -> str:
    """Return the message text of one accepted change."""
    return yaml.safe_dump({
        'node': node_name,
        'applies_from_stamp_ns': None if applies_from_stamp_ns is None
        else int(applies_from_stamp_ns),
        'parameters': {name: plain(value) for name, value in sorted(parameters.items())}})


class ParameterChangeLog:
    """
    The node's publisher of its accepted runtime changes.

    ``next_stamp_ns()`` returns the stamp of the node's next computed step (None
    before its first): a change applied now takes effect there. Each message is
    signed with the run key (ros/run_key.py): the recorder takes no other.
    """

    def __init__(self, node, next_stamp_ns):
        self.node = node
        self.next_stamp_ns = next_stamp_ns
        self.key = run_key.key_from_environment()
        self.publisher = node.create_publisher(String, topics.PARAMETER_CHANGES,
                                               qos.PARAMETER_CHANGES)

    def on_applied(self, parameters: dict) -> None:
        """Publish an accepted change with the step it applies from (ros/runtime_changes.py)."""
        stamp_ns = self.next_stamp_ns()
        self.publisher.publish(String(data=run_key.sign(
            change_yaml(self.node.get_name(), stamp_ns, parameters), self.key)))
        self.node.get_logger().info(
            f'recorded on {topics.PARAMETER_CHANGES}: {sorted(parameters)} from stamp '
            f'{stamp_ns} ns')
