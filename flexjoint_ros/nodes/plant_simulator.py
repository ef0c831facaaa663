"""
plant_simulator: the flexible-joint SCARA (eqs. 2-4) and the graph's time source.

Lockstep (docs/interfaces.md, Time): it publishes the state of step k stamped
t_k = k dt (plant/joint_states, plant/motor_states, and /clock every
``clock_every_n_steps`` steps), waits for axis_controller/motor_torque and
process_force/wrench stamped t_k, integrates to t_k+1 with both held, and
publishes step k+1. Sim time stands still while it waits, so the reply
timeout runs on the steady clock and names the silent topic. Step 0 waits for
discovery: every node in ``wait_for_nodes`` ready and its own publishers
matched. After the last step it publishes run_state ``finished``.

``real_time_factor`` R > 0 paces the lockstep to wall time (``flexjoint run
--rate R``): step k is published no earlier than k dt / R after step 0 (steady
clock), so a cell controller sees the estimates at R x real time. A graph that
cannot keep up runs as fast as it can, and the plant warns how far behind it is.
"""

from dataclasses import asdict, fields
import time

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from .. import __version__
from ..core.excitation import Excitation, ExcitationParams
from ..core.plant import current_loop_step, elastic_torque, step as plant_step
from ..core.robot import RobotModel
from ..core.simulation import initial_state
from ..core.timebase import ns_to_s
from ..core.timeouts import BOUNDS, check_timeout, PlantTimeouts
from ..core.trajectory import LinePath
from ..ros import qos, topics
from ..ros.parameters import (
    build,
    declare,
    declare_dataclass,
    declare_scenario_field,
    declare_setting,
    descriptor_of,
    ParameterError,
    refused_override,
)
from ..ros.spin import exit_with
from ..ros.wire import clock_bytes
from .base import GraphNode

# The steady clock's time in ns: CLOCK_MONOTONIC, the clock of rclpy's STEADY_TIME timers
# below, read without building an rclpy Time twice a step (that and the rclpy Clock message
# of every 10th step took a quarter to two fifths of the plant's own CPU a step,
# bench/graph_speed.py --nodes).
steady_ns = time.monotonic_ns

DEFAULT_NODES = ['encoder_quantizer', 'axis_controller', 'process_force', 'observer',
                 'bag_recorder']

def declare_timeouts(node) -> PlantTimeouts:
    """Declare the timeouts with their ranges (core.timeouts' metadata); return them validated."""
    values = {}
    for f in fields(PlantTimeouts):
        descriptor = descriptor_of(f)
        try:
            values[f.name] = node.declare_parameter(f.name, f.default, descriptor).value
        except InvalidParameterValueException:
            # rclpy's range check refused the override: the core says why, in its words
            given = refused_override(node, f.name, f.default, descriptor)
            try:
                check_timeout(f.name, given)
            except ValueError as error:
                raise ParameterError(f'parameter {f.name!r}: {error}') from None
            raise ParameterError(f'parameter {f.name!r}: {given!r} is out of range') from None
        except ParameterException as error:   # a type clash (an int for a float)
            raise ParameterError(f'parameter {f.name!r}: {error}') from None
    try:
        return PlantTimeouts.from_dict(values)
    except ValueError as error:
        raise ParameterError(f'parameter {error}') from None


class TimeoutUpdates:
    """
    Runtime changes of the timeouts: refused with the core's rule, else applied at once.

    rclpy checks the descriptor range first; the core's check also refuses what a
    range cannot express. Applied after rclpy has stored the value (post-set), as the
    node attribute the watchdog reads at its next tick.
    """

    def __init__(self, node):
        self.node = node
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._apply)

    def _check(self, params) -> SetParametersResult:
        for param in params:
            if param.name in BOUNDS:
                try:
                    check_timeout(param.name, param.value)
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        for param in params:
            if param.name in BOUNDS:
                setattr(self.node, param.name, float(param.value))
                self.node.get_logger().info(f'{param.name} = {param.value:g} s from now on')


class PlantSimulatorNode(GraphNode):
    NODE_NAME = 'plant_simulator'
    EXPECTED_SUBSCRIBERS = {topics.PLANT_JOINT_STATES: 2, topics.PLANT_MOTOR_STATES: 2}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.robot = self.declare_robot()
        self.model = RobotModel(self.robot)
        self.path = build('path', LinePath,
                          declare_dataclass(self, 'path', LinePath(), read_only=True))
        # an identification run starts at its first pose and lasts its poses (core/excitation.py)
        self.excitation = Excitation(build('excitation', ExcitationParams, declare_dataclass(
            self, 'excitation', ExcitationParams(), read_only=True)))
        self.substeps = declare_scenario_field(self, 'plant_substeps', 'plant_substeps')
        # the amplifier's current loop between the commanded torque and the rotor
        self.current_loop_rad_s = float(declare_scenario_field(
            self, 'current_loop_bandwidth_rad_s', 'current_loop_bandwidth_rad_s'))
        duration_s = declare_scenario_field(self, 'scenario.duration_s', 'duration_s')
        self.scenario_name = declare(self, 'scenario.name', 'paper_milling',
                                     'scenario name (run_info)', read_only=True)
        # attributes, read by the watchdog at every tick: a runtime change applies at once
        for name, value in asdict(declare_timeouts(self)).items():
            setattr(self, name, value)
        TimeoutUpdates(self)
        self.clock_every = declare_setting(self, 'clock_every_n_steps')
        self.wait_for_nodes = declare(self, 'wait_for_nodes', DEFAULT_NODES,
                                      'nodes whose ready flag step 0 waits for', read_only=True)
        self.run_info_yaml = declare(self, 'run_info_yaml', '',
                                     'run description (YAML) published on run_info; '
                                     'empty: this node composes one', read_only=True)
        self.real_time_factor = declare_setting(self, 'real_time_factor')
        self.resend_every = declare_setting(self, 'test_resend_every_n_steps')
        if self.substeps < 1:
            raise ParameterError(f"parameter 'plant_substeps': must be >= 1, got {self.substeps}")
        if not self.current_loop_rad_s >= 0.0:
            raise ParameterError("parameter 'current_loop_bandwidth_rad_s': must be >= 0, "
                                 f'got {self.current_loop_rad_s}')
        if duration_s < 0.0:
            raise ParameterError(f"parameter 'scenario.duration_s': must be >= 0, "
                                 f'got {duration_s}')
        run_s = duration_s if duration_s > 0.0 else (
            self.excitation.duration_s if self.excitation.active else self.path.duration_s)
        self.n_steps = int(round(run_s / self.dt_s)) + 1

        self.x = initial_state(self.model, self.path, self.excitation)
        self.step_index = 0
        self.gamma = None
        self.force = None
        self.gamma_applied = (0.0, 0.0)
        self.torque_state = (0.0, 0.0)   # the current loop's torque at t_k, N m
        self.started = False
        self.finished = False
        self.ready_nodes = set()
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.created_ns = steady_ns()
        self.published_ns = None
        self.resent_ns = None
        self.resends = 0
        self.duplicate_replies = 0
        self.paced_start_ns = None   # steady time of step 0 (real_time_factor > 0)
        self.pending_step = False    # a paced step waiting for its due time
        self.behind_warned_ns = 0

        self.joint_pub = self.step_publisher(JointState, topics.PLANT_JOINT_STATES)
        self.motor_pub = self.step_publisher(JointState, topics.PLANT_MOTOR_STATES)
        # replies are expected only once the run has started
        self.step_gate(topics.MOTOR_TORQUE, running=False)
        self.step_gate(topics.PROCESS_WRENCH, running=False)
        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.DEEP)
        self.info_pub = self.create_publisher(String, topics.RUN_INFO, qos.LATCHED)
        self.torque_sub = self.step_subscription(JointState, topics.MOTOR_TORQUE,
                                                 self.on_torque, qos.STEP)
        self.wrench_sub = self.step_subscription(WrenchStamped, topics.PROCESS_WRENCH,
                                                 self.on_wrench, qos.STEP)
        self.ready_sub = self.create_subscription(String, topics.READY, self.on_ready,
                                                  qos.READY)
        self.watchdog = self.create_timer(0.02, self.on_watchdog, clock=self.steady)
        if self.real_time_factor > 0.0:
            self.pacer = self.create_timer(0.0005, self.on_pace, clock=self.steady)

    # -- start ---------------------------------------------------------------------------
    def on_ready(self, msg) -> None:
        self.ready_nodes.add(msg.data)

    def missing_for_start(self) -> list:
        missing = [f'node {n} not ready' for n in self.wait_for_nodes
                   if n not in self.ready_nodes]
        for topic, pub in ((topics.PLANT_JOINT_STATES, self.joint_pub),
                           (topics.PLANT_MOTOR_STATES, self.motor_pub)):
            have, want = pub.get_subscription_count(), self.expected_count(topic)
            if have < want:
                missing.append(f'{topic}: {have} of {want} subscribers')
        for topic, sub in ((topics.MOTOR_TORQUE, self.torque_sub),
                           (topics.PROCESS_WRENCH, self.wrench_sub)):
            if sub.get_publisher_count() < 1:
                missing.append(f'{topic}: no publisher')
        return missing

    def start(self) -> None:
        self.started = True
        info = self.run_info_yaml or yaml.safe_dump({
            'scenario': self.scenario_name, 'package_version': __version__,
            'namespace': self.get_namespace(),
            'plant_simulator': {name: p.value for name, p
                                in self.get_parameters_by_prefix('').items()
                                if name != 'run_info_yaml'}})
        self.info_pub.publish(String(data=info))
        self.publish_run_state('running')
        for gate in self.gates.values():
            gate.start(0)
        self.get_logger().info(f'all nodes ready: running {self.n_steps} steps of '
                               f'{self.dt_s * 1e3:g} ms')
        self.paced_start_ns = steady_ns()
        self.publish_step()

    def publish_run_state(self, state: str, reason: str = '') -> None:
        body = {'state': state, 'steps': self.n_steps, 'clock_every': self.clock_every,
                'completed_steps': self.step_index + (1 if state == 'finished' else 0)}
        if reason:
            body['reason'] = reason
        self.publish_state(body)

    # -- lockstep ------------------------------------------------------------------------
    def publish_step(self) -> None:
        stamp_ns = self.step_index * self.dt_ns
        self._step_messages = self.step_messages(stamp_ns)
        self._publish_step_messages()
        # after the step: no node of the lockstep waits for /clock
        if self.step_index % self.clock_every == 0:
            self.clock_pub.publish(clock_bytes(stamp_ns))
        self.published_ns = steady_ns()
        self.resent_ns = self.published_ns
        if self.resend_every and self.step_index % self.resend_every == 0:
            self.resend_step()

    def _publish_step_messages(self) -> None:
        # the motor states first: their chain to the torque (encoder, then controller) is
        # the longer of the two replies the plant waits for (process_force answers the
        # joint states in one hop)
        self.motor_pub.publish(self._step_messages[1])
        self.joint_pub.publish(self._step_messages[0])

    def step_messages(self, stamp_ns: int) -> tuple:
        """Return the CDR bytes of plant/joint_states and plant/motor_states of this step."""
        x = self.x
        return (self.joint_state_bytes(stamp_ns, x[0:2], x[2:4], elastic_torque(self.model, x)),
                self.joint_state_bytes(stamp_ns, x[4:6], x[6:8], self.gamma_applied))

    def on_torque(self, msg) -> None:
        step = self._read_reply(msg, self.read_step_joint_state, topics.MOTOR_TORQUE)
        if step is not None:
            self.gamma = step[3]
            self._advance()

    def on_wrench(self, msg) -> None:
        step = self._read_reply(msg, self.read_step_wrench, topics.PROCESS_WRENCH)
        if step is not None:
            self.force = step[1]
            self._advance()

    def _read_reply(self, msg, read, topic: str):
        """Return the decoded reply of the current step, else None (see GraphNode)."""
        step = read(msg, topic)
        if step is None:
            return None
        fresh, decoded = step
        if not fresh:
            self.duplicate_replies += 1   # an answer to a resent step: already used
            return None
        return decoded

    def _advance(self) -> None:
        if self.gamma is None or self.force is None:
            return
        if self.step_index == self.n_steps - 1:
            self.finished = True
            self.finished_ns = steady_ns()
            for gate in self.gates.values():
                gate.stop()
            self.publish_run_state('finished')
            self.get_logger().info(f'finished {self.n_steps} steps at t = '
                                   f'{ns_to_s(self.step_index * self.dt_ns):.4f} s')
            return
        self.torque_state, torque = current_loop_step(
            self.current_loop_rad_s, self.torque_state, self.gamma, self.dt_s)
        self.x = plant_step(self.model, self.x, torque, self.force, self.dt_s, self.substeps)
        self.gamma_applied = self.gamma
        self.gamma = self.force = None
        self.step_index += 1
        if self.real_time_factor > 0.0 and not self._due():
            # the reply watchdog counts from now: the step is held on purpose
            self.published_ns = self.resent_ns = steady_ns()
            self.pending_step = True
            return
        self.publish_step()

    # -- pacing (real_time_factor) ---------------------------------------------------------
    def _due(self) -> bool:
        """Return True if the current step's paced wall time has come; warn when behind."""
        now = steady_ns()
        if self.paced_start_ns is None:
            self.paced_start_ns = now
        due = self.paced_start_ns + self.step_index * self.dt_ns / self.real_time_factor
        behind_s = (now - due) * 1e-9
        if behind_s > 0.1 and now - self.behind_warned_ns > 2e9:
            self.behind_warned_ns = now
            speed = self.step_index * self.dt_ns / max(now - self.paced_start_ns, 1)
            self.get_logger().warning(
                f'falling behind --rate {self.real_time_factor:g}: step {self.step_index} is '
                f'{behind_s:.2f} s late; the graph runs at {speed:.3g} x real time')
        return now >= due

    def on_pace(self) -> None:
        if self.pending_step and self._due():
            self.pending_step = False
            self.publish_step()

    def on_watchdog(self) -> None:
        now = steady_ns()
        if self.finished:
            # A slow reader (the recorder) may still be repairing lost samples: they
            # exist only in this process's writer histories, so leave when every
            # reader has acknowledged them, not after a fixed time.
            unacked = self.unacknowledged_topics()
            if not unacked:
                self.finish(0)
            elif now - self.finished_ns > self.linger_s * 1e9:
                self.get_logger().warning(
                    f'leaving after {self.linger_s:g} s with samples not acknowledged on '
                    + ', '.join(unacked))
                self.finish(0)
            return
        if not self.started:
            missing = self.missing_for_start()
            if not missing:
                self.start()
            elif now - self.created_ns > self.start_timeout_s * 1e9:
                self.fail('start timeout after {:g} s: {}'.format(
                    self.start_timeout_s, '; '.join(missing)))
            return
        if now - self.resent_ns > self.resend_after_s * 1e9:
            self.resend_step()
        if now - self.published_ns > self.reply_timeout_s * 1e9:
            silent = [t for t, v in ((topics.MOTOR_TORQUE, self.gamma),
                                     (topics.PROCESS_WRENCH, self.force)) if v is None]
            self.fail(f'no reply on {", ".join(silent)} for step {self.step_index} within '
                      f'{self.reply_timeout_s:g} s')

    def unacknowledged_topics(self) -> list:
        """Topics whose published samples some matched reader has not acknowledged."""
        publishers = [self.clock_pub, self.info_pub, self.state_pub, self.joint_pub,
                      self.motor_pub]
        return sorted({pub.topic_name for pub in publishers
                       if not pub.wait_for_all_acked(Duration(seconds=0))})

    def resend_step(self) -> None:
        """
        Publish the current step's state again (same stamp, same bytes).

        Through the same writers: every reader then sees the repeat after the
        original (a reliable writer's samples arrive in order) and answers it
        from cache; a second writer would let later steps overtake earlier
        ones at a slow reader (the recorder lost samples so, docs/decisions.md).
        """
        self.resends += 1
        self.resent_ns = steady_ns()
        if not self.resend_every:
            self.get_logger().warning(
                f'no reply for step {self.step_index} after {self.resend_after_s:g} s: '
                f'publishing it again ({self.resends} resends so far)',
                throttle_duration_sec=1.0)
        self._publish_step_messages()

    def change_stamp_ns(self):
        """Return the step a change applies from: the timeouts at once, at the current step."""
        return self.step_index * self.dt_ns if self.started else None

    def fail_run(self, reason: str) -> None:
        """End the run as failed (GraphNode.fail_run), with the plant's step counts."""
        self.fail(reason)

    def fail(self, reason: str) -> None:
        if self.exit_code is not None:
            return
        self.get_logger().error(reason)
        self.publish_run_state('failed', reason)
        self.finished = True
        self.finished_ns = steady_ns()
        self.finish(1)


def main(args=None):
    exit_with(PlantSimulatorNode)


if __name__ == '__main__':
    main()
