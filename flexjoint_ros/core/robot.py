"""
Rigid-link model of the 2-axis horizontal SCARA (IBM 7545, Table 1 of the paper).

Kinematics (eq. 1), Jacobian of the tool centre point, inertia matrix D(q) and
centrifugal/Coriolis vector H(q, qd) of eq. 2. The robot moves in the horizontal
plane, so gravity does not enter H.

Assumptions the paper does not state (docs/paper_corrections.md):
- each link's own inertia about its centre of mass is that of a slender rod of
  the link's length, m_i l_i^2 / 12 (overridable with ``link_inertia_kg_m2``);
- the spindle (m_l) is a point mass at the tool centre point, the end of link 2;
- the rotor inertia enters only the motor equation (3), as in the paper's model.

Hot-path functions take and return plain floats (scalar math is several times
faster than numpy on 2x2 arrays); ``*_array`` variants are for whole histories.
"""

from dataclasses import asdict, dataclass
import math
from typing import NamedTuple

import numpy as np

from . import validation as check


@dataclass(frozen=True)
class RobotParams(check.ParameterGroup):
    """
    Table 1 of the paper, with the two corrections of docs/paper_corrections.md.

    Every field is a ROS parameter of the same name (config/robot.yaml).
    """

    link_lengths_m: tuple = check.param((0.40, 0.25), 'l_1, l_2: link lengths (Table 1)',
                                        'm', above=0.0)
    link_masses_kg: tuple = check.param((12.70, 4.35), 'm_1, m_2: link masses (Table 1)',
                                        'kg', above=0.0)
    spindle_mass_kg: float = check.param(
        1.34, 'm_l: spindle mass, a point mass at the tool centre (Table 1)', 'kg', minimum=0.0)
    gear_ratios: tuple = check.param(
        (157.0, 80.0), 'N_1, N_2: gear transmission factors, q_m = theta / N (Table 1)',
        above=0.0)
    joint_stiffness_nm_per_rad: tuple = check.param(
        (3.67e4, 8.90e3), 'K_1, K_2: joint stiffness (Table 1)', 'N m/rad', above=0.0)
    com_distances_m: tuple = check.param(
        (0.153, 0.084), 'r_1, r_2: joint axis to centre of gravity (Table 1)', 'm', minimum=0.0)
    # Table 1 prints K_e2 = 8.90e3, a copy of K_2; the printed gains K_i2, K_p2
    # (eq. 37) are reproduced with K_e2 = K_e1.
    torque_constants_nm_per_v: tuple = check.param(
        (0.1099, 0.1099), 'K_e1, K_e2: motor torque constants (Table 1, K_e2 corrected)',
        'N m/V', above=0.0)
    # Table 1 prints J_m2 = 0.0496, which does not fit K_i2 = 3.00e3 through
    # eq. 37; J_m2 = K_i2 K_e2 / omega_01^2 = 1.018e-4 reproduces K_i2 and K_p2.
    motor_inertias_kg_m2: tuple = check.param(
        (1.50e-4, 1.018e-4), 'J_m1, J_m2: rotor inertias (Table 1, J_m2 corrected)', 'kg m^2',
        above=0.0)
    motor_friction_nms_per_rad: tuple = check.param(
        (7.18e-5, 2.58e-5), 'f_m1, f_m2: motor viscous friction (Table 1)', 'N m s/rad',
        minimum=0.0)
    joint_friction_nms_per_rad: tuple = check.param(
        (10.0, 10.0), 'f_q1, f_q2: joint viscous friction (Table 1)', 'N m s/rad', minimum=0.0)
    # Inertia of each link about its own centre of mass; None: slender rod.
    link_inertia_kg_m2: tuple = check.param(
        None, 'link inertias about their centres of mass; empty: slender rods', 'kg m^2',
        minimum=0.0)

    def validate(self) -> 'RobotParams':
        """Raise ValueError naming the first field that breaks its rule."""
        positive = ('link_lengths_m', 'link_masses_kg', 'gear_ratios',
                    'joint_stiffness_nm_per_rad', 'torque_constants_nm_per_v',
                    'motor_inertias_kg_m2')
        nonnegative = ('com_distances_m', 'motor_friction_nms_per_rad',
                       'joint_friction_nms_per_rad')
        for name in positive:
            check.pair(name, getattr(self, name), positive=True)
        for name in nonnegative:
            check.pair(name, getattr(self, name), nonnegative=True)
        check.scalar('spindle_mass_kg', self.spindle_mass_kg, nonnegative=True)
        if self.link_inertia_kg_m2 is not None:
            check.pair('link_inertia_kg_m2', self.link_inertia_kg_m2, nonnegative=True)
        return self

    def to_dict(self) -> dict:
        """Return the fields as plain lists/floats (YAML and ROS parameter friendly)."""
        out = {}
        for key, value in asdict(self).items():
            out[key] = list(value) if isinstance(value, tuple) else value
        return out


class PlantConstants(NamedTuple):
    """
    The constants of eqs. 2-3 the plant's hot path reads, by name (``RobotModel.constants``).

    plant.derivative unpacks them in one step (4 calls a step: one unpack instead of
    15 attribute reads) from ``RobotModel.plant_constants``, the same values as a
    plain tuple: CPython's fast unpack is for exact tuples (a NamedTuple's costs
    ~0.1 us more, 0.8 us a closed-loop step). test_plant.py holds the unpack's
    names equal to these fields.
    """

    k1: float
    k2: float
    l1: float
    l2: float
    c_a: float
    c_b: float
    c_d: float
    fq1: float
    fq2: float
    n1: float
    n2: float
    fmn2_1: float
    fmn2_2: float
    jmn2_1: float
    jmn2_2: float


class RobotModel:
    """
    Constants derived once from :class:`RobotParams` for the hot path.

    D(q) = [[c_a + 2 c_b cos q2, c_d + c_b cos q2], [c_d + c_b cos q2, c_d]].
    """

    # slots: attribute reads on the hot path are measurably faster
    __slots__ = ('params', 'l1', 'l2', 'c_a', 'c_b', 'c_d', 'n1', 'n2', 'k1', 'k2',
                 'jmn2_1', 'jmn2_2', 'fmn2_1', 'fmn2_2', 'fq1', 'fq2', 'constants',
                 'plant_constants')

    def __init__(self, params: RobotParams):
        params.validate()
        self.params = params
        l1, l2 = params.link_lengths_m
        m1, m2 = params.link_masses_kg
        r1, r2 = params.com_distances_m
        ml = params.spindle_mass_kg
        if params.link_inertia_kg_m2 is None:
            i1, i2 = m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0
        else:
            i1, i2 = params.link_inertia_kg_m2
        self.l1, self.l2 = l1, l2
        self.c_a = i1 + m1 * r1 * r1 + i2 + m2 * (l1 * l1 + r2 * r2) + ml * (l1 * l1 + l2 * l2)
        self.c_b = m2 * l1 * r2 + ml * l1 * l2
        self.c_d = i2 + m2 * r2 * r2 + ml * l2 * l2
        self.n1, self.n2 = params.gear_ratios
        self.k1, self.k2 = params.joint_stiffness_nm_per_rad
        jm1, jm2 = params.motor_inertias_kg_m2
        fm1, fm2 = params.motor_friction_nms_per_rad
        # Motor side in link units (eq. 23): J_m N^2 and F_m = f_m N^2.
        self.jmn2_1, self.jmn2_2 = jm1 * self.n1 ** 2, jm2 * self.n2 ** 2
        self.fmn2_1, self.fmn2_2 = fm1 * self.n1 ** 2, fm2 * self.n2 ** 2
        self.fq1, self.fq2 = params.joint_friction_nms_per_rad
        self.constants = PlantConstants(**{name: getattr(self, name)
                                           for name in PlantConstants._fields})
        self.plant_constants = tuple(self.constants)


# -- eq. 1 and eq. 2's terms, each once --------------------------------------------------
# The *_terms functions are the arithmetic of one equation on given sines and cosines:
# they take floats (the hot paths, math.sin) and arrays (histories, np.sin) alike, so
# the scalar and the array variants below are the same operations, bit for bit.

def tool_position_terms(model, s1, c1, s12, c12) -> tuple:
    """Tool centre point (x, y) of eq. 1 from sin/cos of q1 and q1 + q2, m."""
    return model.l1 * c1 + model.l2 * c12, model.l1 * s1 + model.l2 * s12


def jacobian_terms(model, s1, c1, s12, c12) -> tuple:
    """Jacobian d(x, y)/dq of eq. 1, row-major (j11, j12, j21, j22), m/rad."""
    return (-model.l1 * s1 - model.l2 * s12, -model.l2 * s12,
            model.l1 * c1 + model.l2 * c12, model.l2 * c12)


def inertia_terms(model, cos_q2) -> tuple:
    """Link inertia matrix D(q) of eq. 2 as (d11, d12, d22) from cos q2, kg m^2."""
    bc = model.c_b * cos_q2
    return model.c_a + 2.0 * bc, model.c_d + bc, model.c_d


def coriolis_terms(model, sin_q2, qd1, qd2) -> tuple:
    """Centrifugal and Coriolis torques H(q, qd) of eq. 2 from sin q2, N m."""
    bs = model.c_b * sin_q2
    return -bs * (2.0 * qd1 * qd2 + qd2 * qd2), bs * qd1 * qd1


def solve_jacobian(jac: tuple, v1, v2) -> tuple:
    """J^-1 v for the row-major Jacobian ``jac`` (the joint speeds of a tool velocity)."""
    j11, j12, j21, j22 = jac
    det = j11 * j22 - j12 * j21
    return (j22 * v1 - j12 * v2) / det, (j11 * v2 - j21 * v1) / det


def solve_jacobian_transpose(jac: tuple, t1, t2) -> tuple:
    """J^-T t for the row-major Jacobian ``jac`` (the tool force of joint torques t)."""
    j11, j12, j21, j22 = jac
    det = j11 * j22 - j21 * j12
    return (j22 * t1 - j21 * t2) / det, (j11 * t2 - j12 * t1) / det


def forward_kinematics(model: RobotModel, q1: float, q2: float) -> tuple:
    """Tool centre point (x, y) in m of link angles q (eq. 1)."""
    q12 = q1 + q2
    return tool_position_terms(model, math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12))


def jacobian(model: RobotModel, q1: float, q2: float) -> tuple:
    """Jacobian d(x, y)/dq of eq. 1, row-major (j11, j12, j21, j22), in m/rad."""
    q12 = q1 + q2
    return jacobian_terms(model, math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12))


def tool_point(model: RobotModel, q: tuple, qd: tuple) -> tuple:
    """
    Tool centre (x, y) in m and its velocity J(q) qd in m/s, as one 4-tuple.

    The velocity is eq. 1 differentiated link by link, -l1 s1 qd1 - l2 s12 (qd1 + qd2)
    etc.: J(q) qd with the products grouped per link (test_robot.py holds it to
    jacobian() qd within rounding); the process force of every run reads it.
    """
    q1, q2 = q
    qd1, qd2 = qd
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    w12 = qd1 + qd2
    x, y = tool_position_terms(model, s1, c1, s12, c12)
    return (x, y, -model.l1 * s1 * qd1 - model.l2 * s12 * w12,
            model.l1 * c1 * qd1 + model.l2 * c12 * w12)


def jacobian_rate_times(model: RobotModel, q: tuple, qd: tuple) -> tuple:
    """Jdot(q, qd) qd of eq. 1's Jacobian: the centripetal acceleration of the tool, m/s^2."""
    q1, q2 = q
    w1, w12 = qd[0], qd[0] + qd[1]
    c1, s1 = math.cos(q1), math.sin(q1)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    return (-model.l1 * c1 * w1 * w1 - model.l2 * c12 * w12 * w12,
            -model.l1 * s1 * w1 * w1 - model.l2 * s12 * w12 * w12)


def inverse_kinematics(model: RobotModel, x_m: float, y_m: float, elbow: int = 1) -> tuple:
    """
    Link angles (q1, q2) that put the tool centre point at (x, y).

    ``elbow`` = +1 gives q2 > 0, -1 gives q2 < 0. Raises ValueError if the point
    is outside the annulus the arm can reach.
    """
    if elbow not in (1, -1):
        raise ValueError(f'elbow must be +1 or -1, got {elbow!r}')
    l1, l2 = model.l1, model.l2
    c2 = (x_m * x_m + y_m * y_m - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 - 1e-12 <= c2 <= 1.0 + 1e-12:
        raise ValueError(f'point ({x_m}, {y_m}) m is outside the reachable workspace')
    # a pose from forward_kinematics at full stretch rounds to 1 + eps
    c2 = min(1.0, max(-1.0, c2))
    q2 = elbow * math.acos(c2)
    q1 = math.atan2(y_m, x_m) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return q1, q2


def inertia(model: RobotModel, q2: float) -> tuple:
    """Link inertia matrix D(q) of eq. 2 as (d11, d12, d22), kg m^2."""
    return inertia_terms(model, math.cos(q2))


def coriolis(model: RobotModel, q2: float, qd1: float, qd2: float) -> tuple:
    """Centrifugal and Coriolis torques H(q, qd) of eq. 2 (no gravity in the plane), N m."""
    return coriolis_terms(model, math.sin(q2), qd1, qd2)


def joint_torque(model: RobotModel, q: tuple, q_m: tuple) -> tuple:
    """Joint torque Gamma = K (q_m - q) of eq. 4 in link units, N m."""
    return model.k1 * (q_m[0] - q[0]), model.k2 * (q_m[1] - q[1])


def link_acceleration(model: RobotModel, q2: float, qd: tuple, torque: tuple,
                      external: tuple) -> tuple:
    """
    Eq. 2 solved for qdd: D(q)^-1 [Gamma - H(q, qd) - f_q qd - external], rad/s^2.

    ``torque``: the joint torque K (q_m - q); ``external``: the link torques of the
    environment, J^T F in the plant. D^-1 by Cramer's rule (D is 2x2 and symmetric).
    plant.derivative and the observer's psi (eq. 25) are this, written out for speed;
    test_plant.py and test_observer.py hold them equal to it bit for bit.
    """
    h1, h2 = coriolis(model, q2, qd[0], qd[1])
    d11, d12, d22 = inertia(model, q2)
    r1 = torque[0] - h1 - model.fq1 * qd[0] - external[0]
    r2 = torque[1] - h2 - model.fq2 * qd[1] - external[1]
    det = d11 * d22 - d12 * d12
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det


def inverse_dynamics(model: RobotModel, q: tuple, qd: tuple, qdd: tuple) -> tuple:
    """
    Rigid link-side torque of eq. 2 without process force: D(q) qdd + H(q, qd) + f_q qd, N m.

    The joint torque K (q_m - q) that moves the links along (q, qd, qdd) in free space.
    """
    d11, d12, d22 = inertia(model, q[1])
    h1, h2 = coriolis(model, q[1], qd[0], qd[1])
    return (d11 * qdd[0] + d12 * qdd[1] + h1 + model.fq1 * qd[0],
            d12 * qdd[0] + d22 * qdd[1] + h2 + model.fq2 * qd[1])


def jacobian_transpose_times(model: RobotModel, q: tuple, force: tuple) -> tuple:
    """J(q)^T F of eq. 2: joint torques (N m) of a tool force F (N, base_link axes)."""
    j11, j12, j21, j22 = jacobian(model, q[0], q[1])
    return j11 * force[0] + j21 * force[1], j12 * force[0] + j22 * force[1]


def forward_kinematics_array(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Eq. 1 over a history: q of shape (n, 2) in rad to tool positions (n, 2) in m."""
    q = np.asarray(q, dtype=float)
    q12 = q[..., 0] + q[..., 1]
    return np.stack(tool_position_terms(model, np.sin(q[..., 0]), np.cos(q[..., 0]),
                                        np.sin(q12), np.cos(q12)), axis=-1)


def jacobian_array(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Jacobians over a history: q (n, 2) to (n, 2, 2) in m/rad."""
    q = np.asarray(q, dtype=float)
    q12 = q[..., 0] + q[..., 1]
    terms = jacobian_terms(model, np.sin(q[..., 0]), np.cos(q[..., 0]),
                           np.sin(q12), np.cos(q12))
    return np.stack(terms, axis=-1).reshape(q.shape[:-1] + (2, 2))


def inertia_array(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """D(q) over a history: q (n, 2) to (n, 2, 2) in kg m^2."""
    q = np.asarray(q, dtype=float)
    d11, d12, d22 = inertia_terms(model, np.cos(q[..., 1]))
    out = np.empty(q.shape[:-1] + (2, 2))
    out[..., 0, 0] = d11
    out[..., 0, 1] = out[..., 1, 0] = d12
    out[..., 1, 1] = d22
    return out
