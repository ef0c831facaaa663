"""
The in-process closed loop: the reference the node graph must match sample for sample.

Per control step k, exactly as the graph does it (docs/interfaces.md, Time and lockstep):
1. the plant's state x_k at t_k = k dt is the truth of step k;
2. the encoder measures x_k;
3. the observer integrates from t_k-1 to t_k with the torque of step k-1 and
   the measurement of step k (its estimate is stamped t_k);
4. the axis controllers compute gamma_m,k from the measurement and the
   reference at t_k; the process model computes F_k from x_k;
5. the plant integrates to x_k+1 with gamma_m,k and F_k held.

The real actuator and the damping, each off by default: in step 4 the joint-mode damping
(core/damping.py) with the observer's (or the true) link speed of step k, the
torque limit, and a computation delay (the torque published at t_k is the one
computed at t_k-1); in step 5 the amplifier's current loop between the published
torque and the plant (plant.current_loop_step), whose delivered torque (the
drive's measured current) is what the observer of step k+1 integrates with.

The plant and the process use the true robot (``Scenario.plant_robot``); the
controller's gains, the correction and the observer use the model(s).
"""

from dataclasses import dataclass
import math

import numpy as np

from .controller import CascadeController, ComputationDelay, gains_from_bandwidths, torque_limits
from .correction import PathCorrection
from .damping import damped_reference
from .encoder import EncoderQuantizer
from .excitation import Excitation
from .fsw import FswModel, FswParams
from .kalman import make_observer
from .milling import MillingModel, MillingParams, Workpiece
from .observer import estimate_is_finite, NonFiniteEstimateError, ObserverParams
from .plant import current_loop_step, rest_state, step as plant_step
from .robot import inverse_kinematics, RobotModel, tool_point
from .scenario import ENCODER_CASES, PROCESS_MODELS, Scenario
from .timebase import ns_to_s, period_ns
from .trajectory import joint_reference


@dataclass
class History:
    """Time histories of one run, one row per control step; SI units."""

    stamp_ns: np.ndarray          # (n,) int64
    state: np.ndarray             # (n, 8) plant state, order of plant.py
    measured_q_m: np.ndarray      # (n, 2) encoder position output
    measured_qd_m: np.ndarray     # (n, 2) encoder speed output
    gamma_m: np.ndarray           # (n, 2) rotor torque computed at t_k, held to t_k+1
    force: np.ndarray             # (n, 2) true process force at t_k
    q_ref: np.ndarray             # (n, 2)
    qd_ref: np.ndarray            # (n, 2)
    est_q: np.ndarray             # (n, 2) observer estimate stamped t_k
    est_qd: np.ndarray            # (n, 2)
    est_force: np.ndarray         # (n, 2)
    # (n,) vertical force F_z of the robot on the workpiece (FSW's measured axial force)
    axial_force: np.ndarray = None

    @property
    def t_s(self) -> np.ndarray:
        """Sim time of each row, s: the one conversion (timebase.ns_to_s), as the nodes use."""
        return ns_to_s(self.stamp_ns)

    def __len__(self) -> int:
        return len(self.stamp_ns)


def make_encoder(scenario: Scenario, case: str = None) -> EncoderQuantizer:
    """Return the encoder of a measurement case (default: the scenario's)."""
    quantize_position, speed_source = ENCODER_CASES[case or scenario.encoder_case]
    return EncoderQuantizer(scenario.robot.gear_ratios, scenario.counts_per_rev,
                            speed_source, quantize_position)


def make_process_force(process_model: str, milling: MillingParams, workpiece: Workpiece):
    """Force function (x, y, vx, vy) -> (F_x, F_y) in N of a process model."""
    if process_model == 'milling':
        return MillingModel(milling, workpiece).force
    if process_model == 'none':
        return _no_force
    raise ValueError(f'process_model must be one of {list(PROCESS_MODELS)}, '
                     f'got {process_model!r}')


def _no_force(x_m, y_m, vx_m_s, vy_m_s) -> tuple:
    return (0.0, 0.0)


def make_process_wrench(process_model: str, milling: MillingParams, workpiece: Workpiece,
                        fsw: FswParams, path):
    """
    Force function (t, x, y, vx, vy) -> (F_x, F_y, F_z) in N of a process model.

    F_z is zero but for ``fsw`` (core/fsw.py), whose phases follow the time.
    """
    if process_model == 'fsw':
        return FswModel(fsw, path).wrench
    planar = make_process_force(process_model, milling, workpiece)

    def wrench(t_s, x_m, y_m, vx_m_s, vy_m_s) -> tuple:
        fx, fy = planar(x_m, y_m, vx_m_s, vy_m_s)
        return (fx, fy, 0.0)
    return wrench


def initial_state_of_path(model: RobotModel, path) -> tuple:
    """Plant at rest, joints unloaded, tool at the start of the line."""
    (x0, y0), _ = path.tool_reference(0.0)
    return rest_state(*inverse_kinematics(model, x0, y0, path.elbow))


def initial_state(model: RobotModel, path, excitation: Excitation) -> tuple:
    """Plant at rest, joints unloaded, at the first held pose (identification) or line start."""
    return excitation.initial_state() if excitation.active else initial_state_of_path(model, path)


class ClosedLoop:
    """
    The closed loop's parts and state at step k; :meth:`step` runs step k (module docstring).

    State is explicit so that a run can be stopped, copied and perturbed at a step
    (core/linearization.py): the plant state ``x``, the controller's integrators,
    the observer, the correction's filter, the torque of step k-1.
    """

    def __init__(self, scenario: Scenario, observer_params: ObserverParams = None):
        scenario.validate()
        self.scenario = scenario
        # the model (controller, correction) and the true robot (plant, process): one
        # object when they are equal, so that a run without a true robot is today's
        self.model = model = RobotModel(scenario.robot)
        self.plant_model = plant_model = model if scenario.plant_robot == scenario.robot \
            else RobotModel(scenario.plant_robot)
        self.dt_ns = period_ns(scenario.control_period_s)
        self.dt_s = ns_to_s(self.dt_ns)
        self.encoder = make_encoder(scenario)
        self.controller = CascadeController(
            gains_from_bandwidths(scenario.controller, scenario.robot),
            scenario.robot.gear_ratios, scenario.robot.torque_constants_nm_per_v,
            torque_limits(scenario.controller, scenario.robot),
            scenario.controller.speed_feedforward)
        self.delay = ComputationDelay(scenario.computation_delay_steps)
        self.process_wrench = make_process_wrench(
            scenario.process_model, scenario.milling, scenario.workpiece, scenario.fsw,
            scenario.path)
        # in-plane force of the state at this loop's step k (core/linearization.py's input)
        self.process = lambda x_m, y_m, vx_m_s, vy_m_s: self.process_wrench(
            ns_to_s(self.k * self.dt_ns), x_m, y_m, vx_m_s, vy_m_s)[:2]
        self.observer = make_observer(observer_params or scenario.observer,
                                      RobotModel(scenario.observer_robot))
        # the tool-path correction uses the controller's model (robot.yaml, as the node does)
        self.correction = PathCorrection(scenario.loop_correction, model, scenario.path)
        self.excitation = Excitation(scenario.excitation)
        # the plant node starts from its own (true) robot's inverse kinematics
        self.x = initial_state(plant_model, scenario.path, self.excitation)
        self.gamma_prev = (0.0, 0.0)
        # the amplifier's torque at t_k (its current loop's state), N m at the rotor
        self.torque_state = (0.0, 0.0)
        self.k = 0

    def step(self) -> tuple:
        """Run step k; return its row (stamp_ns, x, q_meas, qd_meas, gamma, F, q_ref, ...)."""
        model, plant_model, dt_s, x, k = self.model, self.plant_model, self.dt_s, self.x, self.k
        stamp_ns = k * self.dt_ns
        t_s = ns_to_s(stamp_ns)
        q_meas, qd_meas = self.encoder.step((x[4], x[5]), (x[6], x[7]), dt_s)
        observer = self.observer
        try:
            if k == 0:
                observer.reset(q_meas, qd_meas)
            else:
                observer.step(q_meas, qd_meas, self.gamma_prev, dt_s)
            q_hat, qd_hat, f_hat = observer.estimate()
        except (OverflowError, ValueError, ZeroDivisionError):
            # a state gone to inf inside the model's trigonometry (math domain error)
            q_hat = (math.nan,) * 2
            qd_hat = f_hat = q_hat
        if not estimate_is_finite(q_hat, qd_hat, f_hat):
            # ends the run here: a non-finite estimate would drive the loop (correction)
            # or the table (NaN compares as a pass) with no word of the cause
            raise NonFiniteEstimateError(observer.params.method, k, t_s)
        # the process force acts on the true tool (the process node reads the true robot)
        fx, fy, fz = self.process_wrench(t_s, *tool_point(plant_model, (x[0], x[1]),
                                                          (x[2], x[3])))
        force = (fx, fy)
        correction = self.correction
        if correction.active:
            # step k's estimate (or true force): the graph's controller waits for it
            source = correction_source(correction.params.mode, f_hat, force)
            q_mref, qd_mref, q_ref, qd_ref = correction.references(t_s, source, dt_s)
        elif self.excitation.active:
            q_ref, qd_ref = self.excitation.reference(t_s)
            q_mref, qd_mref = q_ref, qd_ref
        else:
            q_ref, qd_ref = joint_reference(model, self.scenario.path, t_s)
            q_mref, qd_mref = q_ref, qd_ref
        damping = self.scenario.damping
        if damping.needs_link_speed:
            qd_link = correction_source(damping.mode, qd_hat, (x[2], x[3]))
            q_mref = damped_reference(damping, (model.k1, model.k2), q_mref, qd_link, qd_ref)
        gamma = self.delay.push(self.controller.step(q_mref, qd_mref, q_meas, qd_meas, dt_s,
                                                     qd_ref))
        self.torque_state, applied = current_loop_step(
            self.scenario.current_loop_bandwidth_rad_s, self.torque_state, gamma, dt_s)
        self.x = plant_step(plant_model, x, applied, force, dt_s, self.scenario.plant_substeps)
        # the observer is given the torque the amplifier delivered over the period (its
        # measured current): the command itself with the ideal current loop
        self.gamma_prev = applied
        self.k = k + 1
        return (stamp_ns, x, q_meas, qd_meas, gamma, force, q_ref, qd_ref,
                q_hat, qd_hat, f_hat, fz)


def simulate(scenario: Scenario, n_steps: int = None, progress=None,
             observer_params: ObserverParams = None) -> History:
    """
    Run the closed loop of ``scenario`` for ``n_steps`` control periods.

    ``progress(step, n_steps)`` is called every 10,000 steps if given.
    """
    loop = ClosedLoop(scenario, observer_params)
    if n_steps is None:
        n_steps = int(round(scenario.run_duration_s / loop.dt_s)) + 1
    rows = []
    step = loop.step
    for k in range(n_steps):
        rows.append(step())
        if progress is not None and k % 10000 == 0:
            progress(k, n_steps)
    return _to_history(rows)


def correction_source(mode: str, estimated_force: tuple, true_force: tuple):
    """
    Return what a mode uses: the estimate, the truth, or None (mode ``none``).

    The correction's force fed forward; the damping's link speed fed back (core/damping.py).
    """
    if mode == 'estimated':
        return estimated_force
    if mode == 'truth':
        return true_force
    return None


def _to_history(rows: list) -> History:
    cols = list(zip(*rows))
    arrays = [np.asarray(c, dtype=float) for c in cols[1:]]
    return History(np.asarray(cols[0], dtype=np.int64), *arrays)


def measure(history: History, scenario: Scenario, case: str) -> tuple:
    """Return the measurements (q_m, qd_m), arrays (n, 2), of ``case`` from the true state."""
    encoder = make_encoder(scenario, case)
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    rows = [encoder.step(q, qd, dt_s) for q, qd in zip(history.state[:, 4:6].tolist(),
                                                     history.state[:, 6:8].tolist())]
    q_meas, qd_meas = zip(*rows)
    return np.asarray(q_meas), np.asarray(qd_meas)


def observe_measurements(q_meas: np.ndarray, qd_meas: np.ndarray, gamma_m: np.ndarray,
                         observer_params: ObserverParams, robot, dt_s: float,
                         initial_error: tuple = (0.0, 0.0, 0.0, 0.0),
                         retunes: tuple = ()) -> tuple:
    """
    Run the observer alone over measurement and torque histories, as the node does.

    Sample k uses the measurement of step k and the torque of step k-1. The
    observer starts from the first measurement with the robot at rest (the
    scenarios start at rest, unloaded); ``initial_error`` (dq1, dq2 in rad,
    dF_x, dF_y in N) is added to that start. ``retunes``: (k, ObserverParams)
    pairs, k >= 1 ascending, a runtime retune whose first estimate is sample k
    (the observer's ``retuned``, as the node applies it). ``observer_params.method``
    picks the estimator (kalman.make_observer). Returns (est_q, est_qd, est_force),
    arrays of shape (n, 2).
    """
    observer = make_observer(observer_params, RobotModel(robot))
    if retunes:
        return _observe_retuned(observer, q_meas, qd_meas, gamma_m, dt_s, initial_error,
                                retunes)
    q_list, qd_list, gamma = q_meas.tolist(), qd_meas.tolist(), gamma_m.tolist()
    observer.reset(q_list[0], qd_list[0],
                   q=(q_list[0][0] + initial_error[0], q_list[0][1] + initial_error[1]),
                   force=(initial_error[2], initial_error[3]))
    out = [observer.estimate()]
    step, estimate = observer.step, observer.estimate
    try:
        for k in range(1, len(q_list)):
            step(q_list[k], qd_list[k], gamma[k - 1], dt_s)
            out.append(estimate())
    except (OverflowError, ValueError, ZeroDivisionError):
        raise NonFiniteEstimateError(observer_params.method, len(out), len(out) * dt_s) from None
    return _checked(out, observer_params.method, dt_s)


def _checked(out: list, method: str, dt_s: float) -> tuple:
    """Return (est_q, est_qd, est_force) of a pass; NonFiniteEstimateError at a bad step."""
    q_hat, qd_hat, f_hat = (np.asarray(v) for v in zip(*out))
    finite = np.isfinite(q_hat).all(axis=1) & np.isfinite(qd_hat).all(axis=1) \
        & np.isfinite(f_hat).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise NonFiniteEstimateError(method, k, k * dt_s)
    return q_hat, qd_hat, f_hat


def _observe_retuned(observer, q_meas, qd_meas, gamma_m, dt_s, initial_error,
                     retunes) -> tuple:
    """observe_measurements with retunes: the same loop, run in segments between them."""
    q_list, qd_list, gamma = q_meas.tolist(), qd_meas.tolist(), gamma_m.tolist()
    observer.reset(q_list[0], qd_list[0],
                   q=(q_list[0][0] + initial_error[0], q_list[0][1] + initial_error[1]),
                   force=(initial_error[2], initial_error[3]))
    out = [observer.estimate()]
    pending = list(retunes)
    try:
        for k in range(1, len(q_list)):
            while pending and pending[0][0] <= k:
                observer = observer.retuned(pending.pop(0)[1])
            observer.step(q_list[k], qd_list[k], gamma[k - 1], dt_s)
            out.append(observer.estimate())
    except (OverflowError, ZeroDivisionError):
        raise NonFiniteEstimateError(observer.params.method, len(out), len(out) * dt_s) from None
    return _checked(out, observer.params.method, dt_s)


def observe(history: History, scenario: Scenario, case: str,
            observer_params: ObserverParams = None, robot=None,
            initial_error: tuple = (0.0, 0.0, 0.0, 0.0), retunes: tuple = ()) -> tuple:
    """
    Run the observer alone over a recorded run, with the measurements of ``case``.

    The measurements are re-derived from the recorded true motor state through
    the encoder of ``case``; the torques are the recorded ones. See
    :func:`observe_measurements` for the start, ``retunes`` and the return value.
    """
    q_meas, qd_meas = measure(history, scenario, case)
    return observe_measurements(q_meas, qd_meas, history.gamma_m,
                                observer_params or scenario.observer,
                                robot or scenario.observer_robot,
                                ns_to_s(period_ns(scenario.control_period_s)), initial_error,
                                retunes)
