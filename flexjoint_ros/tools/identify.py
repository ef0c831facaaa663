"""
``flexjoint identify BAG --out FILE [--json]``: the robot of an identification run's bag.

Reads the commanded torque (axis_controller/motor_torque effort) and the encoder's
12-bit motor position (motor_encoder/joint_states) only, no link-side topic, and the
run's excitation and model from run_info; fits core.identification from the model
(the controller's robot: Table 1 unless the run had ``--model``). Writes FILE in
robot.yaml's layout, the model with the identified keys replaced, which ``--model
FILE`` takes (docs/identification.md).
"""

import numpy as np

from ..bag import reader
from ..core.identification import IdentificationError, identify, PARAMETERS
from ..core.timebase import ns_to_s, period_ns
from ..robot_file import robot_file_text
from ..ros import topics
from .bagdata import common_steps, namespace_of, scenario_of, topic_of

UNITS = {'joint_stiffness_nm_per_rad': 'N m/rad', 'motor_inertias_kg_m2': 'kg m^2',
         'motor_friction_nms_per_rad': 'N m s/rad', 'joint_friction_nms_per_rad': 'N m s/rad'}


def motor_side_of(bag_path) -> tuple:
    """Return (scenario, q_m (n, 2), gamma_m (n, 2)): the two topics identify reads."""
    scenario = scenario_of(bag_path)
    if not scenario.excitation.enabled:
        raise IdentificationError(f'{bag_path}: not an identification run (excitation.enabled '
                                  'is false; record config/scenario_identify.yaml)')
    bag = reader.open_bag(bag_path)
    ns = namespace_of(bag)
    enc = reader.read_joint_states(bag, topic_of(bag_path, topics.ENCODER_JOINT_STATES, ns))
    cmd = reader.read_joint_states(bag, topic_of(bag_path, topics.MOTOR_TORQUE, ns))
    n = common_steps(bag_path, {'motor_encoder/joint_states': enc,
                                'axis_controller/motor_torque': cmd})
    return scenario, enc['position'][:n], cmd['effort'][:n]


def identify_bag(bag_path):
    """Return (scenario, core.identification.Identification) of a bag."""
    scenario, q_m, gamma = motor_side_of(bag_path)
    dt_s = ns_to_s(period_ns(scenario.control_period_s))
    try:
        return scenario, identify(q_m, gamma, dt_s, scenario.excitation, scenario.robot)
    except IdentificationError as error:
        raise IdentificationError(f'{bag_path}: {error}') from None


def identified_robot_file(result, bag_path) -> str:
    """robot.yaml's layout (robot_file.robot_file_text): the fitted robot, every set field."""
    return robot_file_text(result.robot, comment=(
        f'Identified from {bag_path} (flexjoint identify): {", ".join(PARAMETERS)};\n'
        'the other keys are the model the fit started from.'))


def format_result(result) -> str:
    """One line per parameter and axis: estimate, 95 % interval, start value."""
    lines = [f'{"parameter":30s} axis {"estimate":>12s} {"95 % interval":>27s} '
             f'{"start":>12s}']
    start = result.start
    for i, name in enumerate(PARAMETERS):
        for axis in range(2):
            k = 2 * i + axis
            lo, hi = result.ci95[k]
            lines.append(f'{name:30s} {axis + 1:4d} {result.values[k]:12.5g} '
                         f'[{lo:12.5g}, {hi:12.5g}] {getattr(start, name)[axis]:12.5g}  '
                         f'{UNITS[name]}')
    lines.append(f'poses: {len(result.spectra)}; weighted residual RMS {result.residual_rms:.3g} '
                 f'(start {result.start_residual_rms:.3g}; 1 = the noise level)')
    return '\n'.join(lines)


def frf_curves(result) -> list:
    """
    Per pose: measured and fitted q_m,i / gamma_j at the lines of axis j (report's figure).

    At a line only axis j excites, Q_i / Gamma_j is G_ij up to the other torque's
    reaction; the model's (G Gamma)_i / Gamma_j is taken the same way, so the two
    curves compare like with like. Returns dicts with f_hz, measured, fitted (m, 2, 2)
    and residual (m, 2): |Q - G Gamma| / |G Gamma| per line and motor.
    """
    from ..core.identification import model_frf
    out = []
    for s in result.spectra:
        frf = model_frf(result.robot, s.pose, s.omega_rad_s, result.dt_s)
        fitted_q = np.einsum('lij,lj->li', frf, s.gamma)
        measured = np.full((len(s.axis), 2, 2), np.nan + 0j)
        fitted = np.full((len(s.axis), 2, 2), np.nan + 0j)
        for line, j in enumerate(s.axis):
            measured[line, :, j] = s.q_m[line] / s.gamma[line, j]
            fitted[line, :, j] = fitted_q[line] / s.gamma[line, j]
        # the equation error of each line relative to the fitted motor line
        residual = np.abs(s.q_m - fitted_q) / np.abs(fitted_q)
        out.append({'pose': s.pose, 'f_hz': s.omega_rad_s / (2 * np.pi), 'axis': s.axis,
                    'measured': measured, 'fitted': fitted, 'residual': residual})
    return out
