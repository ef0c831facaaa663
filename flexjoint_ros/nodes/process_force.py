"""
process_force: the true process force (milling eqs. 5-11, or friction stir welding).

Subscribes plant/joint_states; publishes process_force/wrench stamped as the
state, the in-plane force of the robot on the workpiece in ``tool0`` axes
(parallel to base_link). ``process_model`` selects the process (milling | none
| fsw). With ``fsw`` it also publishes process_force/axial_wrench, the measured
axial force (F_z only; core/fsw.py), and refuses at start a weld whose forces
the robot's motors cannot hold.
"""

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core.fsw import check_holdable, FswModel, FswParams
from ..core.milling import MillingParams, Workpiece
from ..core.robot import RobotModel
from ..core.scenario import PROCESS_MODELS
from ..core.simulation import make_process_wrench, tool_point
from ..core.timebase import ns_to_s
from ..core.trajectory import LinePath
from ..ros import qos, topics
from ..ros.param_log import ParameterChangeLog
from ..ros.parameters import (
    build,
    declare_dataclass,
    declare_scenario_field,
    ParameterError,
    RuntimeUpdates,
)
from ..ros.spin import exit_with
from .base import GraphNode


class ProcessForceNode(GraphNode):
    NODE_NAME = 'process_force'
    # the plant, the recorder and the axis controller (its truth correction); the
    # axial wrench (fsw only): the recorder
    EXPECTED_SUBSCRIBERS = {topics.PROCESS_WRENCH: 3, topics.PROCESS_AXIAL_WRENCH: 1}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        robot = self.declare_robot()
        self.model = RobotModel(robot)
        self.process_model = declare_scenario_field(self, 'process_model', 'process_model')
        if self.process_model not in PROCESS_MODELS:
            raise ParameterError(
                f"parameter 'process_model': must be one of {list(PROCESS_MODELS)}, "
                f'got {self.process_model!r}')
        self.workpiece = build('workpiece', Workpiece,
                               declare_dataclass(self, 'workpiece', Workpiece(), read_only=True))
        # the weld's phases follow the tool line's timeline (core/fsw.py)
        self.path = build('path', LinePath,
                          declare_dataclass(self, 'path', LinePath(), read_only=True))
        self.fsw = build('fsw', FswParams,
                         declare_dataclass(self, 'fsw', FswParams(), read_only=True))
        if self.process_model == 'fsw':
            try:
                check_holdable(FswModel(self.fsw, self.path), robot)
            except ValueError as error:
                raise ParameterError(str(error)) from None
        self.set_milling(build('milling', MillingParams,
                               declare_dataclass(self, 'milling', MillingParams())))
        # new milling values take effect at the next state answered (a resent one is
        # answered from cache): the stamp its gate expects next
        self.param_log = ParameterChangeLog(
            self, lambda: self.gates[topics.PLANT_JOINT_STATES].next_ns)
        RuntimeUpdates(self, {'milling': (MillingParams, self.set_milling)})
        self.pub = self.step_publisher(WrenchStamped, topics.PROCESS_WRENCH)
        publishers = {topics.PROCESS_WRENCH: self.pub}
        self.axial_pub = None
        if self.process_model == 'fsw':
            self.axial_pub = self.step_publisher(WrenchStamped, topics.PROCESS_AXIAL_WRENCH)
            publishers[topics.PROCESS_AXIAL_WRENCH] = self.axial_pub
        self.last_output = None
        self.step_gate(topics.PLANT_JOINT_STATES)
        self.sub = self.step_subscription(JointState, topics.PLANT_JOINT_STATES,
                                          self.on_state, qos.STEP)
        self.start_readiness(publishers, {topics.PLANT_JOINT_STATES: self.sub})

    def set_milling(self, params: MillingParams) -> None:
        self.force = make_process_wrench(self.process_model, params, self.workpiece, self.fsw,
                                         self.path)

    def on_state(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.PLANT_JOINT_STATES)
        if step is None:
            return
        fresh, (stamp_ns, q, qd, _) = step
        if fresh:
            fx, fy, fz = self.force(ns_to_s(stamp_ns), *tool_point(self.model, q, qd))
            axial = (self.wrench_codec.encode_force(stamp_ns, (0.0, 0.0, fz))
                     if self.axial_pub is not None else None)
            self.last_output = (self.wrench_bytes(stamp_ns, (fx, fy)), axial)
        # a resent step is answered from cache: a retune since cannot change a past answer
        planar, axial = self.last_output
        if axial is not None:
            # before the in-plane force: the plant's next state waits for that one only
            self.axial_pub.publish(axial)
        self.pub.publish(planar)


def main(args=None):
    exit_with(ProcessForceNode)


if __name__ == '__main__':
    main()
