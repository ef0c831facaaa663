"""
Flexible-joint plant, eqs. 2-4, in link units on both sides of the gear.

    D(q) qdd = K (q_m - q) - H(q, qd) - f_q qd - J(q)^T F          (2)
    J_m N^2 qdd_m = N gamma_m - K (q_m - q) - f_m N^2 qd_m           (3) with (4)

Eq. 3 is written for the rotor angle theta = N q_m; multiplying it by N gives the
second line, the form of eq. 23. State x = (q1, q2, qd1, qd2, q_m1, q_m2, qd_m1,
qd_m2) as a tuple of floats. Inputs (motor torque gamma_m at the rotor, process
force F in base_link axes) are held constant over a control period, exactly as
the node graph holds them between two messages.
"""

import math

from .robot import RobotModel

STATE_SIZE = 8


def derivative(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple) -> tuple:
    """Right-hand side dx/dt of eqs. 2-4 for state ``x``, torque ``gamma_m`` (N m), force (N)."""
    q1, q2, qd1, qd2, qm1, qm2, qdm1, qdm2 = x
    tau1 = model.k1 * (qm1 - q1)
    tau2 = model.k2 * (qm2 - q2)
    s1, c1 = math.sin(q1), math.cos(q1)
    q12 = q1 + q2
    s12, c12 = math.sin(q12), math.cos(q12)
    fx, fy = force
    # J^T F with J of eq. 1.
    l2s12, l2c12 = model.l2 * s12, model.l2 * c12
    jtf1 = (-model.l1 * s1 - l2s12) * fx + (model.l1 * c1 + l2c12) * fy
    jtf2 = -l2s12 * fx + l2c12 * fy
    bs = model.c_b * math.sin(q2)
    bc = model.c_b * math.cos(q2)
    r1 = tau1 + bs * (2.0 * qd1 * qd2 + qd2 * qd2) - model.fq1 * qd1 - jtf1
    r2 = tau2 - bs * qd1 * qd1 - model.fq2 * qd2 - jtf2
    d11 = model.c_a + 2.0 * bc
    d12 = model.c_d + bc
    d22 = model.c_d
    det = d11 * d22 - d12 * d12
    qdd1 = (d22 * r1 - d12 * r2) / det
    qdd2 = (d11 * r2 - d12 * r1) / det
    qddm1 = (model.n1 * gamma_m[0] - tau1 - model.fmn2_1 * qdm1) / model.jmn2_1
    qddm2 = (model.n2 * gamma_m[1] - tau2 - model.fmn2_2 * qdm2) / model.jmn2_2
    return (qd1, qd2, qdd1, qdd2, qdm1, qdm2, qddm1, qddm2)


def rk4_step(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple, dt_s: float) -> tuple:
    """One classical Runge-Kutta step of :func:`derivative` with inputs held."""
    h = dt_s
    h2 = 0.5 * h
    k1 = derivative(model, x, gamma_m, force)
    k2 = derivative(model, [a + h2 * b for a, b in zip(x, k1)], gamma_m, force)
    k3 = derivative(model, [a + h2 * b for a, b in zip(x, k2)], gamma_m, force)
    k4 = derivative(model, [a + h * b for a, b in zip(x, k3)], gamma_m, force)
    h6 = h / 6.0
    return tuple([xi + h6 * (a + 2.0 * (b + c) + d)
                  for xi, a, b, c, d in zip(x, k1, k2, k3, k4)])


def step(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple, dt_s: float,
         substeps: int = 1) -> tuple:
    """
    Advance the plant over one control period ``dt_s`` with ``substeps`` RK4 steps.

    One RK4 step of 1e-4 s is converged for this plant: its fastest modes (the
    joint resonances, 160-460 rad/s over the workspace) give |lambda dt| < 0.05
    (test_plant.py).
    """
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps!r}')
    h = dt_s / substeps
    for _ in range(substeps):
        x = rk4_step(model, x, gamma_m, force, h)
    return x


def energy(model: RobotModel, x: tuple) -> float:
    """Kinetic plus elastic energy in J: 1/2 qd^T D qd + 1/2 J_m N^2 qd_m^2 + 1/2 K dq^2."""
    q1, q2, qd1, qd2, qm1, qm2, qdm1, qdm2 = x
    bc = model.c_b * math.cos(q2)
    d11, d12, d22 = model.c_a + 2.0 * bc, model.c_d + bc, model.c_d
    link = 0.5 * (d11 * qd1 * qd1 + 2.0 * d12 * qd1 * qd2 + d22 * qd2 * qd2)
    motor = 0.5 * (model.jmn2_1 * qdm1 * qdm1 + model.jmn2_2 * qdm2 * qdm2)
    spring = 0.5 * (model.k1 * (qm1 - q1) ** 2 + model.k2 * (qm2 - q2) ** 2)
    return link + motor + spring


def elastic_torque(model: RobotModel, x: tuple) -> tuple:
    """Joint torque Gamma = K (q_m - q) of eq. 4 in link units, N m."""
    return model.k1 * (x[4] - x[0]), model.k2 * (x[5] - x[1])


def rest_state(q1: float, q2: float) -> tuple:
    """Plant at rest with unloaded springs at link angles (q1, q2)."""
    return (q1, q2, 0.0, 0.0, q1, q2, 0.0, 0.0)
