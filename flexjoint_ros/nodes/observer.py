"""
observer: the estimator of link state and process force (observer.method).

``hgo``: the paper's high-gain observer (eqs. 24-35); ``kalman``, ``ekf``: the
Kalman filters of core/kalman.py (docs/estimators.md).

Subscribes motor_encoder/joint_states and axis_controller/motor_torque. The
estimate stamped t_k uses the measurement of step k and the torque of step
k-1 (applied over [t_k-1, t_k)); it is published on observer/joint_states
(position q_hat, velocity qd_hat, effort the joint torque K (q_m - q_hat)) and
on estimated_wrench (force of the robot on the workpiece, tool0 axes). Off the
lockstep's critical path, it reads with a deep queue and may lag; it never drops
a sample of the graph, and takes each topic's stamps once, in order, from 0.

With ``current_loop_bandwidth_rad_s`` > 0 (set under ``/**`` so that the
plant reads the same) it integrates with the torque the amplifier delivered over
[t_k-1, t_k), the drive's measured current, through the plant's own current-loop
model (core.plant.current_loop_step), not the command.
"""

from collections import deque

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core.bounds import check_integrable
from ..core.kalman import make_observer
from ..core.observer import estimate_is_finite, NonFiniteEstimateError, ObserverParams
from ..core.plant import current_loop_step
from ..core.robot import joint_torque, RobotModel
from ..core.timebase import ns_to_s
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


class ObserverNode(GraphNode):
    NODE_NAME = 'observer'
    # One of each when started by hand (flexjoint play, a cell controller); the runner
    # counts the graph's own (recorder and axis controller) for estimated_wrench. Were a
    # corrected controller to miss the first estimate, the plant's resend brings it again.
    EXPECTED_SUBSCRIBERS = {topics.OBSERVER_JOINT_STATES: 1, topics.ESTIMATED_WRENCH: 1}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # robot.* here is the model the observer assumes: observer.yaml may override it.
        self.model = RobotModel(self.declare_robot())
        params = build('observer', ObserverParams,
                       declare_dataclass(self, 'observer', ObserverParams()))
        self.check_integrable(params)
        self.core = make_observer(params, self.model)
        self.current_loop_rad_s = float(declare_scenario_field(
            self, 'current_loop_bandwidth_rad_s', 'current_loop_bandwidth_rad_s'))
        if not self.current_loop_rad_s >= 0.0:
            raise ParameterError("parameter 'current_loop_bandwidth_rad_s': must be >= 0, "
                                 f'got {self.current_loop_rad_s}')
        self.torque_state = (0.0, 0.0)   # the amplifier's torque at the last stamp, N m
        # a new tuning takes effect at the next estimate (apply_tuning): next_stamp_ns
        self.param_log = ParameterChangeLog(self, lambda: self.next_stamp_ns)
        # a method change (or one adding the ekf/kalman force-rate states) is refused at
        # runtime with the core's reason: the estimators' states differ
        RuntimeUpdates(self, {'observer': (ObserverParams, self.apply_tuning,
                                           lambda p: (check_integrable(p, self.model, self.dt_s),
                                                      self.core.retuned(p)))})
        # The gates pass each topic's steps once, in order, from stamp 0: the queues
        # below hold contiguous stamps (measurements k, k+1, ...; torques k-1, k, ...).
        self.measurements = deque()
        self.torques = deque()
        self.next_stamp_ns = 0
        self.last_estimate = None      # (stamp_ns, joint state bytes, wrench bytes)
        self.est_pub = self.create_publisher(JointState, topics.OBSERVER_JOINT_STATES,
                                             qos.DEEP)
        self.wrench_pub = self.create_publisher(WrenchStamped, topics.ESTIMATED_WRENCH,
                                                qos.DEEP)
        self.step_gate(topics.ENCODER_JOINT_STATES)
        self.step_gate(topics.MOTOR_TORQUE)
        self.meas_sub = self.step_subscription(JointState, topics.ENCODER_JOINT_STATES,
                                               self.on_measurement, qos.DEEP)
        self.torque_sub = self.step_subscription(JointState, topics.MOTOR_TORQUE,
                                                 self.on_torque, qos.DEEP)
        self.start_readiness({topics.OBSERVER_JOINT_STATES: self.est_pub,
                              topics.ESTIMATED_WRENCH: self.wrench_pub},
                             {topics.ENCODER_JOINT_STATES: self.meas_sub,
                              topics.MOTOR_TORQUE: self.torque_sub})

    def check_integrable(self, params: ObserverParams) -> None:
        """Refuse at start a tuning RK4 cannot integrate at the control period (core/bounds)."""
        try:
            check_integrable(params, self.model, self.dt_s)
        except ValueError as error:
            raise ParameterError(f"parameter group 'observer': {error}") from None

    def apply_tuning(self, params: ObserverParams) -> None:
        """Apply new gains from the next step on; the estimate carries over (``retuned``)."""
        # the estimate stamped next_stamp_ns is the first with the new gains; replay
        # applies a recorded change through the same core method
        self.core = self.core.retuned(params)

    def on_measurement(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.ENCODER_JOINT_STATES)
        if step is None:
            return
        if step[0]:
            self.measurements.append(step[1])
            self._advance()
        elif self.last_estimate is not None and self.last_estimate[0] == step[1][0]:
            # a resent step: its estimate again from cache (a corrected controller may be
            # waiting for it), never a second integration
            self.est_pub.publish(self.last_estimate[1])
            self.wrench_pub.publish(self.last_estimate[2])

    def on_torque(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.MOTOR_TORQUE)
        if step is not None and step[0]:
            self.torques.append(step[1][3])
            self._advance()

    def _advance(self) -> None:
        """Estimate every step whose measurement and previous torque have arrived, in order."""
        while self.measurements:
            stamp_ns, q_m, qd_m, _ = self.measurements[0]
            if self.exit_code is not None:
                return
            try:
                if stamp_ns == 0:
                    # first sample: the robot at rest, joints unloaded (docs/interfaces.md)
                    self.core.reset(q_m, qd_m)
                elif self.torques:
                    # the torque stamped t_k-1, applied over [t_k-1, t_k) (as delivered)
                    self.torque_state, torque = current_loop_step(
                        self.current_loop_rad_s, self.torque_state, self.torques.popleft(),
                        self.dt_s)
                    self.core.step(q_m, qd_m, torque, self.dt_s)
                else:
                    return
                estimate = self.core.estimate()
            except (OverflowError, ValueError, ZeroDivisionError):
                estimate = None      # a state gone to inf inside the model's trigonometry
            if estimate is None or not estimate_is_finite(*estimate):
                self._diverged(stamp_ns)
                return
            self.measurements.popleft()
            self.next_stamp_ns = stamp_ns + self.dt_ns
            self._publish(stamp_ns, q_m, estimate)

    def _diverged(self, stamp_ns: int) -> None:
        """End the run: a non-finite estimate, named with its estimator and step."""
        error = NonFiniteEstimateError(self.core.params.method, stamp_ns // self.dt_ns,
                                  ns_to_s(stamp_ns))
        # said on run_state, so that the runner's one failure line names the estimator
        # and the step (not a later reply timeout)
        self.fail_run(f'{self.NODE_NAME}: {error}')

    def _publish(self, stamp_ns: int, q_m, estimate) -> None:
        q_hat, qd_hat, f_hat = estimate
        torque = joint_torque(self.model, q_hat, q_m)
        self.last_estimate = (stamp_ns, self.joint_state_bytes(stamp_ns, q_hat, qd_hat, torque),
                              self.wrench_bytes(stamp_ns, f_hat))
        self.est_pub.publish(self.last_estimate[1])
        self.wrench_pub.publish(self.last_estimate[2])


def main(args=None):
    exit_with(ObserverNode)


if __name__ == '__main__':
    main()
