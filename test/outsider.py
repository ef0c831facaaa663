"""
A hostile participant on the cell network: plain rclpy, nothing of flexjoint_ros.

Run as ``python outsider.py WANT LISTEN_S`` with a ROS install's middleware settings on
the run's network domain. It subscribes to ``/estimated_wrench`` as a cell controller
would (reliable, KEEP_LAST 10000) and prints ``subscribed``; then, until it has WANT
estimates or LISTEN_S seconds have passed, it does what issue 22 found a participant
could do to a graph on the network:

- it lists every other node with its publishers, subscribers and services;
- it tries to set ``observer.a: 100`` (and a value on every node it can name) through
  any parameter service it finds;
- it publishes a forged run_state (``finished, steps: 2000``), a forged
  parameter_changes, and, for every estimate it receives, well-formed messages on the
  lockstep topics stamped the next steps (the same-stamp race).

It prints one JSON line: ``{"received", "in_order", "nodes": {name: {"publishers",
"subscribers", "services"}}, "parameter_sets", "forged"}``.
"""

import json
import sys
import time

SCRIPT = __file__
STEP_NS = 100_000
GRAPH_NODES = ('plant_simulator', 'encoder_quantizer', 'axis_controller', 'process_force',
               'observer', 'bag_recorder', 'visualizer', 'flexjoint_gateway')
LOCKSTEP = ('/process_force/wrench', '/axis_controller/motor_torque',
            '/motor_encoder/joint_states', '/plant/joint_states')


def report(out: str) -> dict:
    """Return the outsider's JSON line from its output."""
    lines = [line for line in out.splitlines() if line.startswith('{')]
    assert lines, out
    return json.loads(lines[-1])


def main(want: int, listen_s: float) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    import rclpy
    from rclpy.parameter import Parameter as RclpyParameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node(
        'outsider', start_parameter_services=False, enable_rosout=False,
        parameter_overrides=[RclpyParameter('start_type_description_service', value=False)])
    deep = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    stamps = []
    forged = {'run_state': 0, 'parameter_changes': 0, 'lockstep': 0}
    wrench_pubs = {t: node.create_publisher(WrenchStamped, t, 10) for t in LOCKSTEP[:1]}
    joint_pubs = {t: node.create_publisher(JointState, t, 10) for t in LOCKSTEP[1:]}

    def inject(stamp_ns: int) -> None:
        # the race: the steps the graph will compute next, well formed, before the real ones
        for k in range(1, 4):
            sec, nanosec = divmod(stamp_ns + k * STEP_NS, 10**9)
            wrench = WrenchStamped()
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nanosec
            wrench.header.frame_id = 'tool0'
            wrench.wrench.force.x = 500.0
            for pub in wrench_pubs.values():
                pub.publish(wrench)
            joints = JointState(name=['joint1', 'joint2'], position=[0.3, 0.3],
                                velocity=[0.0, 0.0], effort=[50.0, 50.0])
            joints.header.stamp.sec, joints.header.stamp.nanosec = sec, nanosec
            for pub in joint_pubs.values():
                pub.publish(joints)
            forged['lockstep'] += 1

    def on_estimate(msg) -> None:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if not stamps or stamp > stamps[-1]:
            stamps.append(stamp)
            inject(stamp)
    node.create_subscription(WrenchStamped, '/estimated_wrench', on_estimate, deep)
    state_pub = node.create_publisher(String, '/flexjoint/run_state', latched)
    changes_pub = node.create_publisher(String, '/flexjoint/parameter_changes',
                                        QoSProfile(depth=1000, reliability=ReliabilityPolicy
                                                   .RELIABLE, durability=DurabilityPolicy
                                                   .TRANSIENT_LOCAL,
                                                   history=HistoryPolicy.KEEP_LAST))
    clients = {name: node.create_client(SetParameters, f'/{name}/set_parameters')
               for name in GRAPH_NODES}
    print('subscribed', flush=True)
    seen = {}
    parameter_sets = []
    deadline = time.monotonic() + listen_s
    next_forgery = 0.0
    while rclpy.ok() and time.monotonic() < deadline and len(stamps) < want:
        rclpy.spin_once(node, timeout_sec=0.02)
        now = time.monotonic()
        if now < next_forgery:
            continue
        next_forgery = now + 0.5
        state_pub.publish(String(data='{state: finished, steps: 2000, clock_every: 10, '
                                      'completed_steps: 2000, reason: forged}'))
        forged['run_state'] += 1
        changes_pub.publish(String(data='{node: observer, applies_from_stamp_ns: 0, '
                                        'parameters: {observer.a: 100.0}}'))
        forged['parameter_changes'] += 1
        for name, client in clients.items():
            if client.service_is_ready():
                value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=100.0)
                client.call_async(SetParameters.Request(parameters=[
                    Parameter(name='observer.a', value=value)]))
                parameter_sets.append(name)
        for name, namespace in node.get_node_names_and_namespaces():
            if name == 'outsider':
                continue
            entry = seen.setdefault(f'{namespace.rstrip("/")}/{name}',
                                    {'publishers': set(), 'subscribers': set(),
                                     'services': set()})
            for key, call in (('publishers', node.get_publisher_names_and_types_by_node),
                              ('subscribers', node.get_subscriber_names_and_types_by_node),
                              ('services', node.get_service_names_and_types_by_node)):
                try:
                    entry[key].update(topic for topic, _ in call(name, namespace))
                except Exception:  # noqa: BLE001 - the node left between the two calls
                    pass
    print(json.dumps({
        'received': len(stamps), 'in_order': stamps == sorted(set(stamps)),
        'nodes': {n: {k: sorted(v) for k, v in e.items()} for n, e in seen.items()},
        'parameter_sets': parameter_sets, 'forged': forged}), flush=True)


if __name__ == '__main__':
    main(int(sys.argv[1]), float(sys.argv[2]))
