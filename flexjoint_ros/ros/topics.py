"""
Topic names (relative, so that a namespace moves a whole robot) and frames.

Every topic of the graph is relative, ``clock`` too: each graph is its own simulation
with its own sim time, so two robots on one domain must not share ``/clock``. In the
default namespace the names resolve as before (``/clock``, ``/plant/joint_states``).
Only ``/diagnostics`` stays absolute, the ROS convention a diagnostic aggregator reads;
its status names carry each node's full name. :func:`resolve` and :func:`relative` are
the one place where a namespace is applied to or stripped from a name (the runner, the
bag tools, play).
"""

import re

CLOCK = 'clock'
PLANT_JOINT_STATES = 'plant/joint_states'
PLANT_MOTOR_STATES = 'plant/motor_states'
ENCODER_JOINT_STATES = 'motor_encoder/joint_states'
MOTOR_TORQUE = 'axis_controller/motor_torque'
PROCESS_WRENCH = 'process_force/wrench'
# FSW only: the measured axial force (F_z of the robot on the workpiece)
PROCESS_AXIAL_WRENCH = 'process_force/axial_wrench'
OBSERVER_JOINT_STATES = 'observer/joint_states'
ESTIMATED_WRENCH = 'estimated_wrench'
RUN_INFO = 'flexjoint/run_info'
RUN_STATE = 'flexjoint/run_state'
READY = 'flexjoint/ready'
PARAMETER_CHANGES = 'flexjoint/parameter_changes'
DIAGNOSTICS = '/diagnostics'
# the visualizer's (nodes/visualizer.py): markers and the tool pose, in base_link
VISUALIZATION_MARKERS = 'visualization/markers'
VISUALIZATION_TOOL_POSE = 'visualization/tool_pose'
VISUALIZATION_TOOL_ERROR = 'visualization/tool_error'
VISUALIZATION_Q_ERROR = 'visualization/q_error'

TOOL_FRAME = 'tool0'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'

# Every topic the recorder takes, with its type.
RECORDED = (
    (CLOCK, 'rosgraph_msgs/msg/Clock'),
    (PLANT_JOINT_STATES, JOINT_STATE_TYPE),
    (PLANT_MOTOR_STATES, JOINT_STATE_TYPE),
    (ENCODER_JOINT_STATES, JOINT_STATE_TYPE),
    (MOTOR_TORQUE, JOINT_STATE_TYPE),
    (PROCESS_WRENCH, WRENCH_TYPE),
    (OBSERVER_JOINT_STATES, JOINT_STATE_TYPE),
    (ESTIMATED_WRENCH, WRENCH_TYPE),
    (RUN_INFO, 'std_msgs/msg/String'),
    (RUN_STATE, 'std_msgs/msg/String'),
    (PARAMETER_CHANGES, 'std_msgs/msg/String'),
)
# Recorded besides RECORDED when process_force runs ``process_model: fsw``.
FSW_RECORDED = ((PROCESS_AXIAL_WRENCH, WRENCH_TYPE),)
# Recorded besides RECORDED when the visualizer runs.
VISUALIZATION_RECORDED = ((VISUALIZATION_MARKERS, 'visualization_msgs/msg/MarkerArray'),
                          (VISUALIZATION_TOOL_POSE, 'geometry_msgs/msg/PoseStamped'),
                          (VISUALIZATION_TOOL_ERROR, 'geometry_msgs/msg/Vector3Stamped'),
                          (VISUALIZATION_Q_ERROR, JOINT_STATE_TYPE))
# Topics with exactly one message per control step.
PER_STEP = (PLANT_JOINT_STATES, PLANT_MOTOR_STATES, ENCODER_JOINT_STATES, MOTOR_TORQUE,
            PROCESS_WRENCH, OBSERVER_JOINT_STATES, ESTIMATED_WRENCH)

# The graph's writer of each recorded per-step topic and of /clock: node names, in the
# graph's namespace. The recorder is ready only once it has matched these
# (ros/lockstep.py, Readiness).
WRITERS = {
    CLOCK: 'plant_simulator',
    PLANT_JOINT_STATES: 'plant_simulator',
    PLANT_MOTOR_STATES: 'plant_simulator',
    ENCODER_JOINT_STATES: 'encoder_quantizer',
    MOTOR_TORQUE: 'axis_controller',
    PROCESS_WRENCH: 'process_force',
    PROCESS_AXIAL_WRENCH: 'process_force',
    OBSERVER_JOINT_STATES: 'observer',
    ESTIMATED_WRENCH: 'observer',
}

ROOT = '/'
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*$')


def namespace(name) -> str:
    """
    Return ``name`` as an absolute ROS namespace ('/' for none); ValueError if it is not one.

    ``robot1`` and ``/robot1/`` give ``/robot1``; each token starts with a letter or ``_``
    and holds letters, digits and ``_`` only (rcl's rule).
    """
    text = str(name or '').strip()
    tokens = [t for t in text.strip('/').split('/')] if text.strip('/') else []
    for token in tokens:
        if not _TOKEN.match(token):
            raise ValueError(f'namespace {text!r}: {token!r} is not a valid name token '
                             '(a letter or _, then letters, digits or _)')
    return ROOT + '/'.join(tokens)


def resolve(ns: str, name: str) -> str:
    """Return the absolute name of topic ``name`` in namespace ``ns`` (absolute names stay)."""
    if name.startswith('/'):
        return name
    return namespace(ns).rstrip('/') + '/' + name


def relative(ns: str, name: str) -> str:
    """Return the graph's relative name of an absolute ``name`` in ``ns``; others unchanged."""
    prefix = namespace(ns).rstrip('/') + '/'
    return name[len(prefix):] if name.startswith(prefix) else name
