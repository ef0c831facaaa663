"""
``flexjoint replay``: re-estimate a recorded run with another observer tuning.

Reads the measurement and command topics of a recorded bag (or, with
``--case``, re-derives the measurements of another case from the recorded
truth), runs the observer core with the new tuning and reports the metrics
against the recorded ground truth, optionally writing a new bag with the new
estimates beside the recorded ones (docs/interfaces.md, Replay).
"""

from dataclasses import asdict, fields

import numpy as np
import yaml

from ..bag import reader
from ..bag.writer import BagWriter, typestore
from ..core import metrics, model_error
from ..core.observer import ObserverParams
from ..core.robot import RobotParams
from ..core.scenario import ENCODER_CASES
from ..core.simulation import measure, observe_measurements
from ..core.timebase import ns_to_s, period_ns
from ..param_files import load_parameter_files, yaml_error_line
from ..ros import topics
from .analysis import windows_of
from .bagdata import history_of, namespace_of, run_info, scenario_of, topic_of
from .param_changes import recorded_observer_retunes

OBSERVER_FIELDS = {f.name for f in fields(ObserverParams)}
ROBOT_FIELDS = {f.name for f in fields(RobotParams)}
# model_error.<group>: the relative error of a parameter group the observer assumes
# (core/model_error.py), applied to the robot of the tuning
MODEL_ERROR_PREFIX = 'model_error.'
# relative, so in the bag's namespace: /recorded/estimated_wrench, /robot1/recorded/...
RECORDED_PREFIX = 'recorded/'
# a weld's axial force too (absent from a milling bag: skipped), so that the --out bag's
# report still draws fsw_phases.png
TRUTH_TOPICS = (topics.PLANT_JOINT_STATES, topics.PLANT_MOTOR_STATES, topics.PROCESS_WRENCH,
                topics.PROCESS_AXIAL_WRENCH, topics.ENCODER_JOINT_STATES, topics.MOTOR_TORQUE,
                topics.CLOCK, topics.RUN_INFO, topics.PARAMETER_CHANGES)


class ReplayError(ValueError):
    """A replay request that cannot run; the message names the parameter or topic."""


def canonical_name(name: str) -> str:
    """Map 'a' to 'observer.a'; keep 'observer.a', 'robot.<field>', 'model_error.<group>'."""
    if name in OBSERVER_FIELDS:
        return f'observer.{name}'
    prefix, _, field = name.partition('.')
    if prefix == 'model_error':
        if field not in model_error.GROUPS:
            raise ReplayError(f'unknown model error group {field!r} '
                              f'(known: {", ".join(model_error.GROUPS)})')
        return name
    if (prefix == 'observer' and field in OBSERVER_FIELDS) or \
            (prefix == 'robot' and field in ROBOT_FIELDS):
        return name
    raise ReplayError(f'unknown observer parameter {name!r} (known: '
                      f'{", ".join(sorted(OBSERVER_FIELDS))}, robot.<Table 1 field>)')


def accepted_names(model_errors: bool = True) -> str:
    """
    Return the names ``-p`` and ``--grid`` take, short, for a command's help.

    From the fields themselves, so the help cannot miss a new one: the observer's
    (bare or as observer.NAME; the bounds and the Kalman filters' as one pattern
    each), robot.<field> and, where the command takes them, model_error.GROUP.
    """
    plain = sorted((n for n in OBSERVER_FIELDS if '_bound_' not in n
                    and not n.startswith('kalman_')), key=str.lower)
    text = ', '.join(plain + ['*_bound_*', 'kalman_*']) + ' (or observer.NAME), robot.<field>'
    if model_errors:
        text += ', model_error.GROUP'
    return text


def parse_assignments(items) -> dict:
    """Parse ['a:=1500', 'G:=2'] to {'observer.a': 1500, 'observer.G': 2} (YAML values)."""
    out = {}
    for item in items or ():
        name, sep, text = item.partition(':=')
        if not sep:
            raise ReplayError(f'-p {item!r}: expected NAME:=VALUE')
        out[canonical_name(name.strip())] = _yaml_value(item, text)
    return out


def parse_model_errors(items) -> dict:
    """Parse ['stiffness=-0.1'] (``--model-error``) to {'model_error.stiffness': -0.1}."""
    out = {}
    for item in items or ():
        group, sep, text = item.partition('=')
        try:
            value = float(text)
        except ValueError:
            value = None
        if not sep or value is None:
            raise ReplayError(f'--model-error {item!r}: expected GROUP=RELATIVE_ERROR '
                              '(stiffness=-0.1 for -10 %)')
        name = canonical_name(MODEL_ERROR_PREFIX + group.strip())
        if name in out:
            raise ReplayError(f'--model-error: {group.strip()} given more than once')
        out[name] = value
    return out


def model_errors_of(changes: dict) -> dict:
    """Return {group: relative error} of the model_error.* entries of ``changes``."""
    return {k[len(MODEL_ERROR_PREFIX):]: v for k, v in (changes or {}).items()
            if k.startswith(MODEL_ERROR_PREFIX)}


def yaml_number(value):
    """Read YAML 1.1 strings such as '1e-5' or '3e5' (no dot, no exponent sign) as numbers."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    if isinstance(value, list):
        return [yaml_number(v) for v in value]
    return value


def _yaml_value(item: str, text: str):
    """
    Read the VALUE of ``-p NAME:=VALUE`` as YAML; a syntax error is a one-line ReplayError.

    '3e5' is a number as in a sweep's --grid (PyYAML's YAML 1.1 reads it as a string, so
    the README's -p kalman_force_rate_psd_n2_s3:=3e5 was refused as 'not a number').
    """
    try:
        return yaml_number(yaml.safe_load(text))
    except yaml.YAMLError as error:
        raise ReplayError(f'-p {item!r}: {yaml_error_line(error)}') from None


def tuning_from_file(path) -> dict:
    """Return observer.* and robot.* of the observer's section of a ROS parameter file."""
    try:
        values = load_parameter_files([path], 'observer')
    except (OSError, ValueError, yaml.YAMLError) as error:
        raise ReplayError(f'--params {path}: {error}') from None
    return {k: v for k, v in values.items() if k.split('.', 1)[0] in ('observer', 'robot')}


def resolve_tuning(recorded: dict, changes: dict) -> tuple:
    """
    Return (ObserverParams, RobotParams, observer.* dict) of the recorded tuning + changes.

    The RobotParams is the one the observer assumes: the recorded robot with the
    ``robot.*`` changes, then the ``model_error.*`` errors applied to it.
    """
    merged = dict(recorded)
    merged.update(changes)
    obs = {k.split('.', 1)[1]: v for k, v in merged.items() if k.startswith('observer.')}
    rob = {k.split('.', 1)[1]: v for k, v in merged.items() if k.startswith('robot.')}
    try:
        params = ObserverParams.from_dict(obs)
        robot = model_error.assumed_robot(RobotParams.from_dict(rob), model_errors_of(merged))
    except (ValueError, TypeError) as error:
        raise ReplayError(f'bad tuning: {error}') from None
    return params, robot, {f'observer.{k}': v for k, v in sorted(obs.items())}


def recorded_tuning(bag) -> dict:
    """Return the observer node's observer.* and robot.* parameters in the bag's run_info."""
    params = run_info(bag)['node_parameters']['observer']
    return {k: v for k, v in params.items() if k.split('.', 1)[0] in ('observer', 'robot')}


def case_measurements(history, scenario, case: str = None) -> tuple:
    """
    Return (case, q_m, qd_m): the recorded measurements, or another case's.

    ``case`` None means the case the bag was recorded with (its recorded
    encoder topic); another case is re-derived from the recorded truth.
    """
    if case is None:
        return scenario.encoder_case, history.measured_q_m, history.measured_qd_m
    if case not in ENCODER_CASES:
        raise ReplayError(f'--case must be one of {list(ENCODER_CASES)}, got {case!r}')
    return (case, *measure(history, scenario, case))


def replay(bag, changes: dict = None, case: str = None) -> dict:
    """
    Re-estimate a bag with a new tuning; return the result dict (and the arrays).

    ``{"case", "tuning", "model_error", "windows": {WINDOW: {METRIC: ..}}}`` plus,
    under ``"_estimates"``, (est_q, est_qd, est_force) for writing a bag.
    ``model_error``: {group: relative error} the assumed robot had ({}: none).
    """
    scenario = scenario_of(bag)
    history = history_of(bag, with_estimates=False)   # the replay makes its own
    changes = changes or {}
    params, robot, tuning = resolve_tuning(recorded_tuning(bag), changes)
    errors = model_error.validate(model_errors_of(changes))
    retunes, used = (), []
    if len(errors) == len(changes):
        # a model error alone keeps the recorded tuning and its retunes
        # the recorded tuning is run_info's plus the run's own retunes, each at its step;
        # a user's tuning replaces it for the whole run (docs/interfaces.md)
        start, retunes, used = recorded_observer_retunes(bag, params, history.stamp_ns)
        if start != params:
            params = start
            tuning = {f'observer.{k}': v for k, v in sorted(asdict(start).items())}
    case, q_meas, qd_meas = case_measurements(history, scenario, case)
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    q_hat, qd_hat, f_hat = observe_measurements(q_meas, qd_meas, history.gamma_m, params,
                                                robot, dt_s, retunes=retunes)
    t_s, x = history.t_s, history.state
    windows = windows_of(scenario, t_s)
    result = {'case': case, 'tuning': tuning, 'model_error': errors, 'tuning_changes': used,
              'window_times': windows, 'windows': {
        name: metrics.window_metrics(t_s, x[:, :2], x[:, 2:4], history.force, q_hat, qd_hat,
                                     f_hat, window)
        for name, window in windows.items()}}
    result['_estimates'] = (history, q_hat, qd_hat, f_hat, q_meas, robot)
    return result


def write_replay_bag(src, dst, result: dict) -> dict:
    """
    Write a new bag: the new estimates, the recorded ones under /recorded/..., the truth.

    Truth, measurement and command topics are copied byte for byte; the new
    estimates are serialized with rosbags' CDR serializer, every array filled.
    """
    from rosbags.typesys.stores.ros2_jazzy import (
        builtin_interfaces__msg__Time as Time,
        geometry_msgs__msg__Vector3 as Vector3,
        geometry_msgs__msg__Wrench as Wrench,
        geometry_msgs__msg__WrenchStamped as WStamped,
        sensor_msgs__msg__JointState as JState,
        std_msgs__msg__Header as Header,
    )

    history, q_hat, qd_hat, f_hat, q_meas, robot = result['_estimates']
    src_bag = reader.open_bag(src)
    store = typestore()
    ns = namespace_of(src)
    names = reader.read_joint_states(
        src_bag, topic_of(src, topics.OBSERVER_JOINT_STATES, ns))['names']
    model_k = np.array(robot.joint_stiffness_nm_per_rad)
    custom = dict(src_bag.custom_data)
    custom['flexjoint_ros.replay'] = yaml.safe_dump({'case': result['case'],
                                                     'tuning': result['tuning'],
                                                     'model_error': result['model_error'],
                                                     'tuning_changes': result['tuning_changes']})
    with BagWriter(dst, custom) as out:
        for topic in TRUTH_TOPICS + (topics.OBSERVER_JOINT_STATES, topics.ESTIMATED_WRENCH):
            name = topic_of(src, topic, ns)
            if name not in src_bag.topics:
                continue
            target = topic_of(src, RECORDED_PREFIX + topic, ns) if topic in (
                topics.OBSERVER_JOINT_STATES, topics.ESTIMATED_WRENCH) else name
            conn = out.add_topic(target, src_bag.topics[name])
            raw = src_bag.raw_messages(name)
            for i in np.argsort(raw.log_time_ns, kind='stable'):
                out.write_raw(conn, int(raw.log_time_ns[i]), raw.message(i))
        js = out.add_topic(topic_of(src, topics.OBSERVER_JOINT_STATES, ns),
                           'sensor_msgs/msg/JointState')
        wr = out.add_topic(topic_of(src, topics.ESTIMATED_WRENCH, ns),
                           'geometry_msgs/msg/WrenchStamped')
        effort = model_k * (q_meas - q_hat)
        for k, stamp in enumerate(history.stamp_ns.tolist()):
            header = Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
                            frame_id='')
            msg = JState(header=header, name=list(names), position=q_hat[k].copy(),
                         velocity=qd_hat[k].copy(), effort=effort[k].copy())
            out.write_raw(js, stamp, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
            wheader = Header(stamp=header.stamp, frame_id=topics.TOOL_FRAME)
            wmsg = WStamped(header=wheader, wrench=Wrench(
                force=Vector3(x=float(f_hat[k, 0]), y=float(f_hat[k, 1]), z=0.0),
                torque=Vector3(x=0.0, y=0.0, z=0.0)))
            out.write_raw(wr, stamp, store.serialize_cdr(wmsg, 'geometry_msgs/msg/WrenchStamped'))
    return reader.topic_counts(dst)


def public(result: dict) -> dict:
    """Return the JSON part of a replay result."""
    return {'case': result['case'], 'tuning': result['tuning'],
            'model_error': result['model_error'], 'tuning_changes': result['tuning_changes'],
            'windows': result['windows']}

