"""
visualizer: the run as markers for Foxglove and RViz, off the lockstep's critical path.

Subscribes, best effort, to plant/joint_states (true link angles), observer/joint_states
(estimated), process_force/wrench (true force) and estimated_wrench; it publishes nothing
the graph reads. Every 1 / ``visualizer.rate_hz`` of sim time (a whole number of control
periods), once the four messages of that stamp have arrived, it publishes
visualization/markers (visualization_msgs/MarkerArray: ros/markers.py lists the
markers) and visualization/tool_pose (geometry_msgs/PoseStamped of the true tool
centre point), both in ``base_link`` and stamped with that sim time, so no /tf is needed;
and, for plots, visualization/tool_error (geometry_msgs/Vector3Stamped: x along the path,
y across it (left), m, the true tool against the desired) and visualization/q_error
(sensor_msgs/JointState of estimate minus truth: link angle, link speed, joint torque).

Best effort on purpose: a best-effort reader costs its writer one send per sample and
never a resend or a wait, so a slow visualizer can lose frames but cannot slow the
lockstep. A frame whose parts did not all arrive is skipped and counted (the
``incomplete`` frames on /diagnostics). A message that is not the graph's (malformed,
another joint order, non-finite) is dropped and counted like everywhere else.
"""

from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..codec import MessageError, stamp_ns as wire_stamp_ns
from ..core import metrics, scene
from ..core.fsw import FswParams
from ..core.milling import Workpiece
from ..core.robot import RobotModel
from ..core.scenario import PROCESS_MODELS
from ..core.timebase import ns_to_s
from ..core.trajectory import LinePath
from ..ros import lockstep, markers, qos, topics
from ..ros.parameters import build, declare_dataclass, declare_scenario_field, ParameterError
from ..ros.spin import exit_with
from .base import GraphNode

# Best effort, deep: the reader's history holds what the executor has not taken yet
# (1 s of the graph's steps), and a best-effort writer never waits for it.
WATCH = QoSProfile(depth=10000, reliability=ReliabilityPolicy.BEST_EFFORT,
                   history=HistoryPolicy.KEEP_LAST)


class VisualizerNode(GraphNode):
    NODE_NAME = 'visualizer'
    # none when started by hand (RViz or Foxglove take the markers when they come); the
    # runner expects the recorder on both topics
    EXPECTED_SUBSCRIBERS = {}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = RobotModel(self.declare_robot())
        process_model = declare_scenario_field(self, 'process_model', 'process_model')
        if process_model not in PROCESS_MODELS:
            raise ParameterError(
                f"parameter 'process_model': must be one of {list(PROCESS_MODELS)}, "
                f'got {process_model!r}')
        workpiece = build('workpiece', Workpiece,
                          declare_dataclass(self, 'workpiece', Workpiece(), read_only=True))
        self.path = path = build('path', LinePath,
                     declare_dataclass(self, 'path', LinePath(), read_only=True))
        # fsw.* is declared so that the shared scenario file's weld section is not unknown
        build('fsw', FswParams, declare_dataclass(self, 'fsw', FswParams(), read_only=True))
        self.params = build('visualizer', scene.SceneParams,
                            declare_dataclass(self, 'visualizer', scene.SceneParams(),
                                              read_only=True))
        self.static = {'outlines': scene.workpiece_outlines(process_model, workpiece, path),
                       'path': scene.path_line(path)}
        self.frames = scene.FrameBuffer(scene.frame_period_ns(self.params, self.dt_ns),
                                        self.params.trace_points)
        self.marker_pub = self.create_publisher(MarkerArray, topics.VISUALIZATION_MARKERS,
                                                qos.DEEP)
        self.pose_pub = self.create_publisher(PoseStamped, topics.VISUALIZATION_TOOL_POSE,
                                              qos.DEEP)
        self.tool_error_pub = self.create_publisher(
            Vector3Stamped, topics.VISUALIZATION_TOOL_ERROR, qos.DEEP)
        self.q_error_pub = self.create_publisher(JointState, topics.VISUALIZATION_Q_ERROR,
                                                 qos.DEEP)
        self.published = 0
        subs = {}
        for topic, msg_type, part, codec in (
                (topics.PLANT_JOINT_STATES, JointState, 'q', self.joint_codec),
                (topics.OBSERVER_JOINT_STATES, JointState, 'q_estimated', self.joint_codec),
                (topics.PROCESS_WRENCH, WrenchStamped, 'force', self.wrench_codec),
                (topics.ESTIMATED_WRENCH, WrenchStamped, 'force_estimated',
                 self.wrench_codec)):
            subs[topic] = self.create_subscription(
                msg_type, topic, self._reader(topic, part, codec), WATCH, raw=True)
        self.start_readiness({topics.VISUALIZATION_MARKERS: self.marker_pub,
                              topics.VISUALIZATION_TOOL_POSE: self.pose_pub,
                              topics.VISUALIZATION_TOOL_ERROR: self.tool_error_pub,
                              topics.VISUALIZATION_Q_ERROR: self.q_error_pub}, subs)

    def _reader(self, topic: str, part: str, codec):
        wants = self.frames.wants

        def on_message(data) -> None:
            try:
                stamp_ns = wire_stamp_ns(data)
            except ValueError as error:
                self.drops.drop(topic, lockstep.MALFORMED, str(error))
                return
            if not wants(stamp_ns):
                return       # not a frame's stamp: most messages end here, undecoded
            try:
                decoded = codec.decode(data)
            except MessageError as error:
                self.drops.drop(topic, lockstep.MALFORMED, error.reason)
                return
            # JointState: (position, velocity, effort); WrenchStamped: the force
            skipped = self.frames.incomplete
            frame = self.frames.add(stamp_ns, part,
                                    decoded[1:] if codec is self.joint_codec else decoded[1])
            if frame is not None:
                self._publish(*frame)
            if self.frames.incomplete > skipped:
                self.get_logger().warning(
                    f'{self.frames.incomplete} frames skipped so far: not all four messages '
                    'of their stamp arrived (best effort; the graph is not affected)',
                    throttle_duration_sec=5.0)
        return on_message

    def _publish(self, stamp_ns: int, frame: dict) -> None:
        q, q_hat = frame['q'], frame['q_estimated']
        tool = scene.arm_points(self.model, q[0])[2]
        trace = self.frames.add_to_trace(tool)
        self.marker_pub.publish(markers.scene_markers(stamp_ns, self.model, self.params,
                                                      frame, trace, self.static))
        self.pose_pub.publish(markers.tool_pose(stamp_ns, tool))
        along, across = metrics.tool_errors(self.model, np.array([q[0]]), self.path,
                                            np.array([ns_to_s(stamp_ns)]))
        self.tool_error_pub.publish(markers.tool_error(stamp_ns, along[0], across[0]))
        # estimate minus truth: link angle, link speed, joint torque K (q_m - q)
        self.q_error_pub.publish(self.joint_state_bytes(
            stamp_ns, *(tuple(e - t for e, t in zip(est, true)) for est, true in zip(q_hat, q))))
        self.published += 1


    def close(self) -> None:
        self.get_logger().info(f'published {self.published} frames, skipped '
                               f'{self.frames.incomplete} incomplete ones')


def main(args=None):
    exit_with(VisualizerNode)


if __name__ == '__main__':
    main()
