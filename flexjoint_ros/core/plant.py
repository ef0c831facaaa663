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

from .robot import inertia, joint_torque, RobotModel

STATE_SIZE = 8


def derivative(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple) -> tuple:
    """
    Right-hand side dx/dt of eqs. 2-4 for state ``x``, torque ``gamma_m`` (N m), force (N).

    Eq. 2 is robot.link_acceleration with the torques robot.joint_torque and
    robot.jacobian_transpose_times, written out here: the hot loop of every run, and
    calling those three (six calls with their own) costs about a tenth of a step
    (docs/decisions.md). test_plant.py holds this equal to them bit for bit.
    """
    q1, q2, qd1, qd2, qm1, qm2, qdm1, qdm2 = x
    # the names of robot.PlantConstants, in its order (test_plant.py checks this unpack)
    (k1, k2, l1, l2, c_a, c_b, c_d, fq1, fq2, n1, n2, fmn2_1, fmn2_2, jmn2_1,
     jmn2_2) = model.plant_constants
    tau1 = k1 * (qm1 - q1)
    tau2 = k2 * (qm2 - q2)
    s1, c1 = math.sin(q1), math.cos(q1)
    q12 = q1 + q2
    s12, c12 = math.sin(q12), math.cos(q12)
    fx, fy = force
    # J^T F with J of eq. 1.
    l2s12, l2c12 = l2 * s12, l2 * c12
    jtf1 = (-l1 * s1 - l2s12) * fx + (l1 * c1 + l2c12) * fy
    jtf2 = -l2s12 * fx + l2c12 * fy
    bs = c_b * math.sin(q2)
    bc = c_b * math.cos(q2)
    r1 = tau1 + bs * (2.0 * qd1 * qd2 + qd2 * qd2) - fq1 * qd1 - jtf1
    r2 = tau2 - bs * qd1 * qd1 - fq2 * qd2 - jtf2
    d11 = c_a + 2.0 * bc
    d12 = c_d + bc
    d22 = c_d
    det = d11 * d22 - d12 * d12
    qdd1 = (d22 * r1 - d12 * r2) / det
    qdd2 = (d11 * r2 - d12 * r1) / det
    qddm1 = (n1 * gamma_m[0] - tau1 - fmn2_1 * qdm1) / jmn2_1
    qddm2 = (n2 * gamma_m[1] - tau2 - fmn2_2 * qdm2) / jmn2_2
    return (qd1, qd2, qdd1, qdd2, qdm1, qdm2, qddm1, qddm2)


def rk4_step(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple, dt_s: float) -> tuple:
    """
    One classical Runge-Kutta step of :func:`derivative` with inputs held.

    Written out per component (no per-stage list building): the hot loop of every
    run. The arithmetic is that of x + (h/2) k etc., operation for operation.
    """
    h = dt_s
    h2 = 0.5 * h
    x1, x2, x3, x4, x5, x6, x7, x8 = x
    a1, a2, a3, a4, a5, a6, a7, a8 = derivative(model, x, gamma_m, force)
    b1, b2, b3, b4, b5, b6, b7, b8 = derivative(
        model, (x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, x4 + h2 * a4,
                x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7, x8 + h2 * a8), gamma_m, force)
    c1, c2, c3, c4, c5, c6, c7, c8 = derivative(
        model, (x1 + h2 * b1, x2 + h2 * b2, x3 + h2 * b3, x4 + h2 * b4,
                x5 + h2 * b5, x6 + h2 * b6, x7 + h2 * b7, x8 + h2 * b8), gamma_m, force)
    d1, d2, d3, d4, d5, d6, d7, d8 = derivative(
        model, (x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4,
                x5 + h * c5, x6 + h * c6, x7 + h * c7, x8 + h * c8), gamma_m, force)
    h6 = h / 6.0
    return (x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1), x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
            x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3), x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4),
            x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5), x6 + h6 * (a6 + 2.0 * (b6 + c6) + d6),
            x7 + h6 * (a7 + 2.0 * (b7 + c7) + d7), x8 + h6 * (a8 + 2.0 * (b8 + c8) + d8))


def step(model: RobotModel, x: tuple, gamma_m: tuple, force: tuple, dt_s: float,
         substeps: int = 1) -> tuple:
    """
    Advance the plant over one control period ``dt_s`` with ``substeps`` RK4 steps.

    One RK4 step of 1e-4 s is converged for this plant: its fastest modes (the
    joint resonances, 160-460 rad/s over the workspace) give |lambda dt| < 0.05
    (test_plant.py).
    """
    if substeps == 1:
        return rk4_step(model, x, gamma_m, force, dt_s)
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps!r}')
    h = dt_s / substeps
    for _ in range(substeps):
        x = rk4_step(model, x, gamma_m, force, h)
    return x


def energy(model: RobotModel, x: tuple) -> float:
    """Kinetic plus elastic energy in J: 1/2 qd^T D qd + 1/2 J_m N^2 qd_m^2 + 1/2 K dq^2."""
    q1, q2, qd1, qd2, qm1, qm2, qdm1, qdm2 = x
    d11, d12, d22 = inertia(model, q2)
    link = 0.5 * (d11 * qd1 * qd1 + 2.0 * d12 * qd1 * qd2 + d22 * qd2 * qd2)
    motor = 0.5 * (model.jmn2_1 * qdm1 * qdm1 + model.jmn2_2 * qdm2 * qdm2)
    spring = 0.5 * (model.k1 * (qm1 - q1) ** 2 + model.k2 * (qm2 - q2) ** 2)
    return link + motor + spring


def elastic_torque(model: RobotModel, x: tuple) -> tuple:
    """Joint torque Gamma = K (q_m - q) of eq. 4 in link units, N m, of the state ``x``."""
    return joint_torque(model, x[0:2], x[4:6])


def rest_state(q1: float, q2: float) -> tuple:
    """Plant at rest with unloaded springs at link angles (q1, q2)."""
    return (q1, q2, 0.0, 0.0, q1, q2, 0.0, 0.0)


def current_loop_step(bandwidth_rad_s: float, torque: tuple, command: tuple,
                      dt_s: float) -> tuple:
    """
    One period of the amplifier's first-order current loop: return (torque at t_k+1, mean).

    gamma' = w_c (gamma_cmd - gamma) with the command held over the period, solved
    exactly: gamma(t) = gamma_cmd + (gamma_k - gamma_cmd) e^(-w_c t). The plant's RK4
    holds its torque input over the period, so it is given the exact mean of that
    response, gamma_cmd + (gamma_k - gamma_cmd) (1 - e^(-w_c dt)) / (w_c dt): the
    impulse the rotor receives over the period is exact, only its timing inside the
    period is lost (a fraction of dt, against joint modes 30x slower). ``bandwidth_rad_s``
    0 is the ideal loop: the command itself, both ways.
    """
    if bandwidth_rad_s == 0.0:
        return command, command
    decay = math.exp(-bandwidth_rad_s * dt_s)
    mean_part = -math.expm1(-bandwidth_rad_s * dt_s) / (bandwidth_rad_s * dt_s)
    out, mean = [0.0, 0.0], [0.0, 0.0]
    for axis in range(2):
        gap = torque[axis] - command[axis]
        out[axis] = command[axis] + gap * decay
        mean[axis] = command[axis] + gap * mean_part
    return (out[0], out[1]), (mean[0], mean[1])
