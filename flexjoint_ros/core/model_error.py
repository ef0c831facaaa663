"""
The robot model an observer assumes when the true robot differs from it.

A model error is a relative error per parameter group: the observer assumes
``(1 + e) p`` for every parameter ``p`` of the group, where the plant has ``p``.
The groups are the parameters of :class:`~flexjoint_ros.core.robot.RobotParams`
the observer's equations use (eqs. 2-3, 23-25):

- ``stiffness``: the joint stiffness K;
- ``rotor_inertia``: the rotor inertia J_m (J_m N^2 on the link side);
- ``link_mass``: the link masses, the spindle mass and the links' own inertias
  (derived from the masses unless ``link_inertia_kg_m2`` is given, then scaled
  with them): D(q) and H(q, qd) scale by (1 + e), the centres of mass stay;
- ``joint_friction``: the link-side viscous friction f_q;
- ``motor_friction``: the motor-side viscous friction f_m (F_m = f_m N^2).

Lengths, gear ratios and torque constants are not in any group: they are read
off drawings and data sheets, not identified.
"""

from dataclasses import replace
import math

from .robot import RobotParams

# group -> RobotParams fields scaled by (1 + e); a None field (derived) is left None
GROUPS = {
    'stiffness': ('joint_stiffness_nm_per_rad',),
    'rotor_inertia': ('motor_inertias_kg_m2',),
    'link_mass': ('link_masses_kg', 'spindle_mass_kg', 'link_inertia_kg_m2'),
    'joint_friction': ('joint_friction_nms_per_rad',),
    'motor_friction': ('motor_friction_nms_per_rad',),
}
# A relative error must keep every parameter positive and stay an error, not a
# different robot: |e| < 1.
LIMIT = 1.0


def validate(errors: dict) -> dict:
    """
    Return ``errors`` ({group: relative error}) checked, with float values.

    Raises ValueError naming an unknown group, or a value that is not a finite
    number in (-1, 1).
    """
    out = {}
    for group, value in dict(errors or {}).items():
        if group not in GROUPS:
            raise ValueError(f'unknown model error group {group!r} '
                             f'(known: {", ".join(GROUPS)})')
        if isinstance(value, (bool, str, bytes)) or not isinstance(value, (int, float)):
            raise ValueError(f'model error {group} must be a number (a relative error, '
                             f'-0.1 for -10 %), got {value!r}')
        e = float(value)
        if not (math.isfinite(e) and -LIMIT < e < LIMIT):
            raise ValueError(f'model error {group} must be a relative error in '
                             f'(-{LIMIT:g}, {LIMIT:g}) (-0.1 for -10 %), got {value!r}')
        out[group] = e
    return out


def _scaled(value, factor: float):
    if value is None:
        return None
    if isinstance(value, tuple):
        return tuple(v * factor for v in value)
    return value * factor


def assumed_robot(true_robot: RobotParams, errors: dict) -> RobotParams:
    """
    Return the RobotParams an observer assumes: ``true_robot`` with ``errors`` applied.

    Each field of a group is multiplied by (1 + e); a group at 0 (or absent) is
    left as it is, so no error returns ``true_robot`` itself, bit for bit.
    """
    changes = {}
    for group, e in validate(errors).items():
        if e == 0.0:
            continue
        for name in GROUPS[group]:
            changes[name] = _scaled(getattr(true_robot, name), 1.0 + e)
    if not changes:
        return true_robot
    return replace(true_robot, **changes).validate()


def label(errors: dict) -> str:
    """Return 'nominal model' or e.g. 'model stiffness -10%, link_mass +5%' (nonzero groups)."""
    parts = [f'{group} {100.0 * e:+.3g}%' for group, e in validate(errors).items() if e != 0.0]
    return 'model ' + ', '.join(parts) if parts else 'nominal model'


def on_assumed_model(scenario, errors: dict):
    """
    Return ``scenario`` with its plant true and every model user on the assumed model.

    The plant (and the process) keep ``scenario.plant_robot``; the controller's gains,
    the correction, the damping (``robot``) and the observer (``observer_robot``) assume
    :func:`assumed_robot` of it with ``errors``: a robot measured 10-20 % off, as in
    the robustness table (bench/robustness.py). ``scenario`` is any object with those three fields
    (core/scenario.py's Scenario); no errors return it unchanged.
    """
    truth = scenario.plant_robot
    assumed = assumed_robot(truth, errors)
    if assumed is truth and scenario.robot == truth and scenario.observer_robot == truth:
        return scenario
    return replace(scenario, robot=assumed, observer_robot=assumed, plant_robot=truth)
