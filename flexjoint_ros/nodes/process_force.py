"""
process_force: the true process force of the machining process (milling eqs. 5-11).

Subscribes plant/joint_states; publishes process_force/wrench stamped as the
state, the force of the robot on the workpiece in ``tool0`` axes (parallel to
base_link). ``process_model`` selects the process (milling | none; friction
stir welding is a later model).
"""

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core.milling import MillingParams, Workpiece
from ..core.robot import RobotModel
from ..core.scenario import PROCESS_MODELS
from ..core.simulation import make_process_force, tool_point
from ..ros import qos, topics
from ..ros.param_log import ParameterChangeLog
from ..ros.parameters import build, declare, declare_dataclass, ParameterError, RuntimeUpdates
from ..ros.spin import exit_with
from .base import GraphNode


class ProcessForceNode(GraphNode):
    NODE_NAME = 'process_force'
    EXPECTED_SUBSCRIBERS = {topics.PROCESS_WRENCH: 2}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = RobotModel(self.declare_robot())
        self.process_model = declare(self, 'process_model', 'milling',
                                     f'process: {" | ".join(PROCESS_MODELS)}', read_only=True)
        if self.process_model not in PROCESS_MODELS:
            raise ParameterError(
                f"parameter 'process_model': must be one of {list(PROCESS_MODELS)}, "
                f'got {self.process_model!r}')
        self.workpiece = build('workpiece', Workpiece,
                               declare_dataclass(self, 'workpiece', Workpiece(), read_only=True))
        self.set_milling(build('milling', MillingParams,
                               declare_dataclass(self, 'milling', MillingParams())))
        # new milling values take effect at the next state answered: after last_stamp_ns
        self.param_log = ParameterChangeLog(self, lambda: None if self.last_stamp_ns is None
                                            else self.last_stamp_ns + self.dt_ns)
        RuntimeUpdates(self, {'milling': (MillingParams, self.set_milling)},
                       self.param_log.on_applied)
        self.pub = self.step_publisher(WrenchStamped, topics.PROCESS_WRENCH)
        self.last_stamp_ns = None
        self.sub = self.step_subscription(JointState, topics.PLANT_JOINT_STATES,
                                          self.on_state, qos.STEP)
        self.start_readiness({topics.PROCESS_WRENCH: self.pub},
                             {topics.PLANT_JOINT_STATES: self.sub})

    def set_milling(self, params: MillingParams) -> None:
        self.force = make_process_force(self.process_model, params, self.workpiece)

    def on_state(self, msg) -> None:
        read = self.read_step_joint_state(msg, topics.PLANT_JOINT_STATES)
        if read is None:
            return
        stamp_ns, q, qd, _ = read
        force = self.force(*tool_point(self.model, q, qd))
        msg = self.wrench_bytes(stamp_ns, force)
        if stamp_ns == self.last_stamp_ns:
            self.republish(topics.PROCESS_WRENCH, msg)   # a resent step
            return
        self.last_stamp_ns = stamp_ns
        self.publisher_of(topics.PROCESS_WRENCH).publish(msg)


def main(args=None):
    exit_with(ProcessForceNode)


if __name__ == '__main__':
    main()
