"""
axis_controller: both axes' cascade controllers (eqs. 37-38, Fig. 6) and the path correction.

Subscribes motor_encoder/joint_states; for the measurement stamped t_k it
computes the joint references at t_k (inverse kinematics of the tool line)
and the rotor torques, and publishes axis_controller/motor_torque stamped t_k
(position = q_ref, velocity = qd_ref, effort = gamma_m). With
``correction.mode`` ``estimated`` (``truth``) it first waits for
estimated_wrench (process_force/wrench) stamped t_k and servoes the motors to
the corrected references of core/correction.py, so that the link, not the
motor, follows the path. With ``wait_for_estimate`` it also waits for
observer/joint_states stamped t_k before answering.

With ``damping.mode`` ``estimated`` (``truth``) it waits for the link
speed of step k, observer/joint_states (plant/joint_states), and damps the joint
modes through the motor reference (core/damping.py); ``controller.voltage_limit_v``
limits the torque (anti-windup); ``computation_delay_steps`` 1 publishes at t_k the
torque computed at t_k-1 (the one the amplifier applies over [t_k, t_k+1)).
"""

from dataclasses import replace

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core.bounds import check_loop_stable
from ..core.controller import (
    CascadeController,
    ComputationDelay,
    ControllerParams,
    gains_from_bandwidths,
    torque_limits,
)
from ..core.correction import CorrectionParams, PathCorrection
from ..core.damping import damped_reference, DampingParams
from ..core.excitation import Excitation, ExcitationParams
from ..core.robot import RobotModel
from ..core.scenario import Scenario
from ..core.timebase import ns_to_s
from ..core.trajectory import joint_reference, LinePath
from ..ros import qos, topics
from ..ros.param_log import ParameterChangeLog
from ..ros.parameters import (
    build,
    declare,
    declare_dataclass,
    declare_scenario_field,
    ParameterError,
    RuntimeUpdates,
)
from ..ros.spin import exit_with
from .base import GraphNode


class AxisControllerNode(GraphNode):
    NODE_NAME = 'axis_controller'
    EXPECTED_SUBSCRIBERS = {topics.MOTOR_TORQUE: 3}
    # the force each correction mode feeds forward (core.simulation.correction_source)
    FORCE_TOPICS = {'estimated': topics.ESTIMATED_WRENCH, 'truth': topics.PROCESS_WRENCH}
    # the link state whose speed each damping mode feeds back (core.simulation.correction_source)
    LINK_TOPICS = {'estimated': topics.OBSERVER_JOINT_STATES, 'truth': topics.PLANT_JOINT_STATES}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.robot = self.declare_robot()
        self.model = RobotModel(self.robot)
        self.path = build('path', LinePath,
                          declare_dataclass(self, 'path', LinePath(), read_only=True))
        # the identification run's references (core/excitation.py), in place of the path's
        self.excitation = Excitation(build('excitation', ExcitationParams, declare_dataclass(
            self, 'excitation', ExcitationParams(), read_only=True)))
        params = build('controller', ControllerParams,
                       declare_dataclass(self, 'controller', ControllerParams()))
        self.controller = CascadeController(gains_from_bandwidths(params, self.robot),
                                            self.robot.gear_ratios,
                                            self.robot.torque_constants_nm_per_v,
                                            torque_limits(params, self.robot),
                                            params.speed_feedforward)
        # the damping and the delay are chosen at start: each changes what a step waits for
        self.damping = build('damping', DampingParams,
                             declare_dataclass(self, 'damping', DampingParams(), read_only=True))
        delay_steps = declare_scenario_field(self, 'computation_delay_steps',
                                             'computation_delay_steps')
        if delay_steps not in (0, 1):
            raise ParameterError("parameter 'computation_delay_steps': must be 0 or 1, "
                                 f'got {delay_steps}')
        self.delay = ComputationDelay(delay_steps)
        self.wait_for_estimate = declare(
            self, 'wait_for_estimate', False,
            'answer step k only after the observer estimate stamped t_k', read_only=True)
        # new gains take effect at the next measurement answered (a resent one is
        # answered from cache): the one waiting for its estimate, else the gate's next
        self.param_log = ParameterChangeLog(self, lambda: (
            self.pending_measurement[0] if self.pending_measurement is not None
            else self.gates[topics.ENCODER_JOINT_STATES].next_ns))
        self.correction = PathCorrection(
            build('correction', CorrectionParams,
                  declare_dataclass(self, 'correction', CorrectionParams())),
            self.model, self.path)
        self.controller_params = params
        self.loop_settings = {'robot': self.robot, 'path': self.path, 'damping': self.damping,
                              'control_period_s': self.dt_s,
                              'computation_delay_steps': delay_steps}
        if (params, self.correction.params) != (ControllerParams(), CorrectionParams()) \
                or self.loop_settings != self._default_loop_settings():
            # the shipped tuning is stable (test_loop_stability.py): the check costs 0.2 s
            try:
                self.check_stable(params, self.correction.params)
            except ValueError as error:
                raise ParameterError(f"parameter group 'controller': {error}") from None
        RuntimeUpdates(self, {
            'controller': (ControllerParams, self.apply_gains, self.check_controller_update),
            'correction': (CorrectionParams, self.correction.set_params,
                           lambda p: (self.correction.check_runtime(p),
                                      self.check_stable(self.controller_params, p)))})
        self.pending_measurement = None
        self.estimate_stamp_ns = None
        self.last_output = None
        self.pub = self.step_publisher(JointState, topics.MOTOR_TORQUE)
        self.step_gate(topics.ENCODER_JOINT_STATES)
        self.sub = self.step_subscription(JointState, topics.ENCODER_JOINT_STATES,
                                          self.on_measurement, qos.STEP)
        subs = {topics.ENCODER_JOINT_STATES: self.sub}
        # The correction's forces, read whatever the mode (it may change at runtime) so
        # that their gates stay in step: the estimate and the truth of each step.
        # Ready once the mode's own force has a publisher (the other is not awaited).
        self.forces = {}
        for mode, topic in self.FORCE_TOPICS.items():
            self.step_gate(topic)
            sub = self.step_subscription(
                WrenchStamped, topic, lambda data, t=topic: self.on_force(t, data), qos.DEEP)
            if mode == self.correction.params.mode:
                subs[topic] = sub
        # the link states of the damping: step k's (stamp, q, qd) per topic (qd is fed back)
        self.link_states = {}
        link_topic = self.LINK_TOPICS.get(self.damping.mode)
        if self.wait_for_estimate or link_topic == topics.OBSERVER_JOINT_STATES:
            self.step_gate(topics.OBSERVER_JOINT_STATES)
            self.est_sub = self.step_subscription(JointState, topics.OBSERVER_JOINT_STATES,
                                                  self.on_estimate, qos.DEEP)
            subs[topics.OBSERVER_JOINT_STATES] = self.est_sub
        if link_topic == topics.PLANT_JOINT_STATES:
            self.step_gate(topics.PLANT_JOINT_STATES)
            subs[topics.PLANT_JOINT_STATES] = self.step_subscription(
                JointState, topics.PLANT_JOINT_STATES, self.on_link_state, qos.DEEP)
        self.start_readiness({topics.MOTOR_TORQUE: self.pub}, subs)

    def _default_loop_settings(self) -> dict:
        default = Scenario()
        return {name: (self.dt_s if name == 'control_period_s' else getattr(default, name))
                for name in self.loop_settings}

    def check_stable(self, controller: ControllerParams, correction: CorrectionParams) -> None:
        """
        Refuse a tuning whose closed loop is unstable (core/bounds.check_loop_stable).

        The loop of this node's robot, path, damping and actuator with ``controller``
        and ``correction``; the rest (observer, process) the shipped scenario's.
        """
        check_loop_stable(replace(Scenario(), controller=controller, correction=correction,
                                  **self.loop_settings))

    def check_controller_update(self, params: ControllerParams) -> None:
        """Refuse a runtime update of the controller that is start only, or unstable."""
        if params.speed_feedforward != self.controller_params.speed_feedforward:
            # switched in motion, the rotor-speed reference would step by N qd_ref
            raise ValueError('speed_feedforward is start only: switched in motion it steps '
                             'the rotor-speed reference by N qd_ref')
        self.check_stable(params, self.correction.params)

    def apply_gains(self, params: ControllerParams) -> None:
        self.controller_params = params
        self.controller.set_gains(gains_from_bandwidths(params, self.robot))
        self.controller.set_torque_limits(torque_limits(params, self.robot))
        self.controller.set_speed_feedforward(params.speed_feedforward)

    def on_measurement(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.ENCODER_JOINT_STATES)
        if step is None:
            return
        fresh, read = step
        if not fresh:
            # a resent step: answer again without stepping the integrators twice (unless
            # the answer still waits for its estimate: it goes out once that arrives)
            if self.pending_measurement is None:
                self.pub.publish(self.last_output)
            return
        self.pending_measurement = read
        self._answer()

    def on_force(self, topic: str, msg) -> None:
        step = self.read_step_wrench(msg, topic)
        if step is not None and step[0]:
            # step k's force arrives once; step k+1's needs step k's torque first
            self.forces[topic] = step[1]
            self._answer()

    def on_estimate(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.OBSERVER_JOINT_STATES)
        if step is not None and step[0]:
            # the estimate of step k arrives once; step k+1's needs step k's torque first
            self.estimate_stamp_ns = step[1][0]
            self.link_states[topics.OBSERVER_JOINT_STATES] = step[1][:3]
            self._answer()

    def on_link_state(self, msg) -> None:
        step = self.read_step_joint_state(msg, topics.PLANT_JOINT_STATES)
        if step is not None and step[0]:
            # the true link state of step k (the damping's bound, mode truth)
            self.link_states[topics.PLANT_JOINT_STATES] = step[1][:3]
            self._answer()

    def _answer(self) -> None:
        if self.pending_measurement is None:
            return
        stamp_ns, q_m, qd_m, _ = self.pending_measurement
        if self.wait_for_estimate and self.estimate_stamp_ns != stamp_ns:
            # The estimate of step k is available here for a correction of the
            # references; the control law of the paper does not use it.
            return
        correction = self.correction
        force = None
        if correction.params.needs_force:
            stamp_and_force = self.forces.get(self.FORCE_TOPICS[correction.params.mode])
            if stamp_and_force is None or stamp_and_force[0] != stamp_ns:
                return
            force = stamp_and_force[1]
        link = None
        if self.damping.needs_link_speed:
            link = self.link_states.get(self.LINK_TOPICS[self.damping.mode])
            if link is None or link[0] != stamp_ns:
                return
        self.pending_measurement = None
        t_s = ns_to_s(stamp_ns)
        if correction.active:
            q_mref, qd_mref, q_ref, qd_ref = correction.references(t_s, force, self.dt_s)
        elif self.excitation.active:
            q_ref, qd_ref = self.excitation.reference(t_s)
            q_mref, qd_mref = q_ref, qd_ref
        else:
            q_ref, qd_ref = joint_reference(self.model, self.path, t_s)
            q_mref, qd_mref = q_ref, qd_ref
        if link is not None:
            q_mref = damped_reference(self.damping, (self.model.k1, self.model.k2), q_mref,
                                      link[2], qd_ref)
        gamma = self.delay.push(self.controller.step(q_mref, qd_mref, q_m, qd_m, self.dt_s,
                                                     qd_ref))
        self.last_output = self.joint_state_bytes(stamp_ns, q_ref, qd_ref, gamma)
        self.pub.publish(self.last_output)


def main(args=None):
    exit_with(AxisControllerNode)


if __name__ == '__main__':
    main()
