"""
A recorded run read back as a core History plus the scenario it ran.

Metadata keys (docs/interfaces.md): the recorder writes ``flexjoint_ros.run_info``
(YAML: scenario name, package version, every node's parameters) into the
bag's custom data, and the same text is recorded on /flexjoint/run_info.
"""

import numpy as np
import yaml

from ..bag import reader
from ..core.scenario import scenario_from_parameters
from ..core.simulation import History
from ..ros import topics

RUN_INFO_KEY = 'flexjoint_ros.run_info'


def _abs(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def run_info(path) -> dict:
    """Return the run description of a bag: custom metadata, else the run_info message."""
    text = reader.custom_data(path).get(RUN_INFO_KEY)
    if not text:
        messages = reader.read_strings(path, _abs(topics.RUN_INFO))
        if not messages:
            raise reader.BagError(f'{path}: no run_info in metadata or on {topics.RUN_INFO}: '
                                  'not a flexjoint_ros bag')
        text = messages[0][1]
    info = yaml.safe_load(text)
    if not isinstance(info, dict) or 'node_parameters' not in info:
        raise reader.BagError(f'{path}: run_info has no node_parameters: '
                              'not a flexjoint_ros bag')
    return info


def scenario_of(path, overrides: dict = None):
    """Return the :class:`Scenario` a bag was recorded with."""
    info = run_info(path)
    return scenario_from_parameters(info['node_parameters'], info.get('scenario'), overrides)


def history_of(path, with_estimates: bool = True) -> History:
    """
    Every per-step topic of a bag as a History; BagError names a missing or short topic.

    ``with_estimates=False`` skips the recorded estimates (a replay makes its own):
    ``est_*`` are then NaN, and two of the seven topics are not read.
    """
    bag = reader.open_bag(path)   # once: its summary serves every topic
    js = reader.read_joint_states(bag, _abs(topics.PLANT_JOINT_STATES))
    ms = reader.read_joint_states(bag, _abs(topics.PLANT_MOTOR_STATES))
    enc = reader.read_joint_states(bag, _abs(topics.ENCODER_JOINT_STATES))
    cmd = reader.read_joint_states(bag, _abs(topics.MOTOR_TORQUE))
    force = reader.read_wrenches(bag, _abs(topics.PROCESS_WRENCH))
    stamp = js['stamp_ns']
    if with_estimates:
        est = reader.read_joint_states(bag, _abs(topics.OBSERVER_JOINT_STATES))
        est_force = reader.read_wrenches(bag, _abs(topics.ESTIMATED_WRENCH))
    else:
        nan = np.full((len(stamp), 2), np.nan)
        est = {'stamp_ns': stamp, 'position': nan, 'velocity': nan}
        est_force = {'stamp_ns': stamp, 'force': nan}
    for name, part in (('plant/motor_states', ms), ('motor_encoder/joint_states', enc),
                       ('axis_controller/motor_torque', cmd), ('observer/joint_states', est),
                       ('process_force/wrench', force), ('estimated_wrench', est_force)):
        if not np.array_equal(part['stamp_ns'], stamp):
            raise reader.BagError(
                f'{path}: {name} has {len(part["stamp_ns"])} samples whose stamps do not match '
                f'the {len(stamp)} of plant/joint_states')
    state = np.concatenate([js['position'], js['velocity'], ms['position'], ms['velocity']],
                           axis=1)
    return History(stamp_ns=stamp.astype(np.int64), state=state,
                   measured_q_m=enc['position'], measured_qd_m=enc['velocity'],
                   gamma_m=cmd['effort'], force=force['force'][:, :2],
                   q_ref=cmd['position'], qd_ref=cmd['velocity'],
                   est_q=est['position'], est_qd=est['velocity'],
                   est_force=est_force['force'][:, :2])
