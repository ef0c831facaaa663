"""
Friction stir welding force: plunge, dwell, weld, retract (the paper's second process).

The paper names FSW but prints no force model; this one is documented with its
sources and the values taken in docs/fsw_model.md. Per control step it is a
closed-form function of the time t and the tool-centre velocity (no internal
state), so the graph's node and the core loop give the same numbers.

Timeline, from the tool line (``path.*``): the tool plunges over ``plunge_s`` and
dwells over ``dwell_s``, both inside the path's first dwell and ending when the
path starts to move; the weld is the traverse (the path's motion, with its
quintic speed ramps); the tool retracts over ``retract_s`` once the path stops.
The plunge depth z(t) (pin tip below the sheet surface) follows the quintic
smoothstep between 0 and pin length + shoulder plunge depth, so every force is
continuous (C1 in time) through the phase changes.

Forces (robot on the workpiece):
- temperature: the peak temperature ratio of Arbegast & Hartley (1998),
  T / T_s = K (omega^2 / (v 10^4))^alpha (omega in rpm, v the seam's traverse
  speed in inch/min), capped at ``temperature_ratio_max``; from the plunge's start
  the temperature rises from room temperature toward it with the thermal time
  constant tau = (D_s / 2)^2 / a of the material (a: thermal diffusivity);
- hot flow stress: the thermal-softening term of Johnson & Cook (1983),
  sigma = A (1 - T*^m), T* = (T - T_room) / (T_s - T_room);
- axial force along the tool axis: F_a = c_a sigma (A_pin(z) + A_shoulder(z)),
  the pin end area pi D_p^2 / 4 engaging over its tip chamfer and the shoulder
  ring pi (D_s^2 - D_p^2) / 4 over the shoulder's plunge depth (in full contact at
  the set depth: the material the heel displaces fills the tilted shoulder's
  front, which is what the practice of setting the plunge depth aims at);
- traverse force along the seam: F_t = c_t sigma D_p L(z) tanh(v / v_c), the
  flow stress on the pin's projected immersed area, vanishing smoothly at rest;
- side force toward the advancing side: F_s = k_s F_t;
- the tilted axis puts F_a sin(tilt) in the plane, along the seam.

The planar robot carries the in-plane force (F_x, F_y); the vertical component
F_a cos(tilt) acts out of the plane (the axis the model does not have) and is
what the paper's cell measures with its force sensor.
"""

from dataclasses import dataclass
import math

from . import validation as check
from .robot import inverse_kinematics, jacobian_transpose_times, RobotModel

ROTATION_DIRECTIONS = ('ccw', 'cw')
ROOM_TEMPERATURE_C = 20.0
INCH_M = 0.0254


@dataclass(frozen=True)
class Material:
    """Constants of one workpiece material (sources: docs/fsw_model.md)."""

    solidus_c: float              # T_s, deg C
    yield_mpa: float              # Johnson-Cook A, MPa
    softening_exponent: float     # Johnson-Cook m
    diffusivity_m2_s: float       # thermal diffusivity k / (rho c), m^2/s


MATERIALS = {
    'aa1050': Material(646.0, 30.0, 1.0, 9.1e-5),
    'aa6061': Material(582.0, 324.0, 1.34, 6.9e-5),
    'aa2024': Material(502.0, 265.0, 1.0, 5.0e-5),
}


@dataclass(frozen=True)
class FswParams(check.ParameterGroup):
    """One FSW seam's process and tool; each field is a ROS parameter ``fsw.*``."""

    material: str = check.param('aa6061', 'workpiece material: aa6061 | aa2024 | aa1050 '
                                '(docs/fsw_model.md)')
    rotation_speed_rpm: float = check.param(2000.0, 'tool rotation speed', 'rpm', above=0.0)
    rotation_direction: str = check.param('ccw', 'tool rotation, ccw | cw seen from +z (above '
                                          'the sheet)')
    shoulder_diameter_m: float = check.param(0.006, 'shoulder diameter, above the pin '
                                             'diameter', 'm', above=0.0)
    pin_diameter_m: float = check.param(0.002, 'pin diameter, below the shoulder diameter', 'm',
                                        above=0.0)
    pin_length_m: float = check.param(0.0008, 'pin length; pin_length_m + plunge_depth_m '
                                      'inside sheet_thickness_m', 'm', above=0.0)
    sheet_thickness_m: float = check.param(0.001, 'sheet thickness', 'm', above=0.0)
    plunge_depth_m: float = check.param(0.00008, 'shoulder heel below the surface', 'm',
                                        above=0.0)
    tilt_deg: float = check.param(1.0, 'tool tilt', 'deg', minimum=0.0, maximum=5.0)
    plunge_s: float = check.param(1.0, 'plunge time, ending when the path starts to move', 's',
                                  above=0.0)
    dwell_s: float = check.param(0.5, 'dwell before the traverse', 's', minimum=0.0)
    retract_s: float = check.param(0.3, 'retract time from the moment the path stops', 's',
                                   above=0.0)
    # calibration factors: docs/fsw_model.md (AA6061, 6 mm plate: 12 kN / 1.2 kN)
    axial_pressure_factor: float = check.param(0.43, 'axial force calibration factor '
                                               '(docs/fsw_model.md)', above=0.0)
    traverse_pressure_factor: float = check.param(0.40, 'traverse force calibration factor '
                                                  '(docs/fsw_model.md)', above=0.0)
    side_force_ratio: float = check.param(0.2, 'side to traverse force', minimum=-1.0,
                                          maximum=1.0)
    onset_speed_m_s: float = check.param(5e-4, 'traverse speed at which the traverse force '
                                         'builds up', 'm/s', above=0.0)
    heat_index_k: float = check.param(0.7, 'heat index constant K (docs/fsw_model.md)',
                                      above=0.0)
    heat_index_alpha: float = check.param(0.05, 'heat index exponent alpha (docs/fsw_model.md)',
                                          above=0.0, maximum=1.0)
    temperature_ratio_max: float = check.param(0.95, 'largest weld temperature over solidus',
                                               above=0.0, maximum=1.0)
    pin_chamfer_m: float = check.param(0.0002, 'pin chamfer, at most pin_length_m', 'm',
                                       above=0.0)
    # the holding check: the motor's torque at the servo amplifier's full command
    command_limit_v: float = check.param(10.0, "servo amplifier's full command (the holding "
                                         'check)', 'V', above=0.0)

    def validate(self) -> 'FswParams':
        check.choice('material', self.material, tuple(MATERIALS))
        check.scalar('rotation_speed_rpm', self.rotation_speed_rpm, positive=True)
        check.choice('rotation_direction', self.rotation_direction, ROTATION_DIRECTIONS)
        shoulder = check.scalar('shoulder_diameter_m', self.shoulder_diameter_m, positive=True)
        pin = check.scalar('pin_diameter_m', self.pin_diameter_m, positive=True)
        if pin >= shoulder:
            raise ValueError(f'pin_diameter_m ({pin}) must be smaller than '
                             f'shoulder_diameter_m ({shoulder})')
        length = check.scalar('pin_length_m', self.pin_length_m, positive=True)
        sheet = check.scalar('sheet_thickness_m', self.sheet_thickness_m, positive=True)
        depth = check.scalar('plunge_depth_m', self.plunge_depth_m, positive=True)
        if length + depth >= sheet:
            raise ValueError(f'pin_length_m + plunge_depth_m ({length + depth:.6g}) must stay '
                             f'inside sheet_thickness_m ({sheet}): the pin would go through')
        check.scalar('tilt_deg', self.tilt_deg, minimum=0.0, maximum=5.0)
        check.scalar('plunge_s', self.plunge_s, positive=True)
        check.scalar('dwell_s', self.dwell_s, nonnegative=True)
        check.scalar('retract_s', self.retract_s, positive=True)
        check.scalar('axial_pressure_factor', self.axial_pressure_factor, positive=True)
        check.scalar('traverse_pressure_factor', self.traverse_pressure_factor, positive=True)
        check.scalar('side_force_ratio', self.side_force_ratio, minimum=-1.0, maximum=1.0)
        check.scalar('onset_speed_m_s', self.onset_speed_m_s, positive=True)
        check.scalar('heat_index_k', self.heat_index_k, positive=True)
        check.scalar('heat_index_alpha', self.heat_index_alpha, positive=True, maximum=1.0)
        check.scalar('temperature_ratio_max', self.temperature_ratio_max, positive=True,
                     maximum=1.0)
        chamfer = check.scalar('pin_chamfer_m', self.pin_chamfer_m, positive=True)
        if chamfer > length:
            raise ValueError(f'pin_chamfer_m ({chamfer}) must not exceed pin_length_m '
                             f'({length})')
        check.scalar('command_limit_v', self.command_limit_v, positive=True)
        return self


def smoothstep(tau: float) -> float:
    """Quintic 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1], clipped (as trajectory.py's ramps)."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 1.0
    return tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def steady_temperature_ratio(params: FswParams, speed_m_s: float) -> float:
    """Arbegast & Hartley's T / T_s = K (omega^2 / (v 10^4))^alpha, capped (v -> 0)."""
    cap = params.temperature_ratio_max
    v_ipm = speed_m_s * 60.0 / INCH_M
    if v_ipm <= 0.0:
        return cap
    index = params.rotation_speed_rpm ** 2 / (v_ipm * 1e4)
    return min(cap, params.heat_index_k * index ** params.heat_index_alpha)


def flow_stress_pa(material: Material, temperature_ratio: float) -> float:
    """Johnson & Cook's thermal softening A (1 - T*^m) at T = ratio T_s (deg C), Pa."""
    t_c = temperature_ratio * material.solidus_c
    homologous = (t_c - ROOM_TEMPERATURE_C) / (material.solidus_c - ROOM_TEMPERATURE_C)
    homologous = min(max(homologous, 0.0), 1.0)
    return material.yield_mpa * 1e6 * (1.0 - homologous ** material.softening_exponent)


class FswModel:
    """The FSW force of :class:`FswParams` along a tool line (``trajectory.LinePath``)."""

    def __init__(self, params: FswParams, path):
        self.params = params = params.validate()
        self.path = path.validate()
        check_timeline(params, path)
        self.material = MATERIALS[params.material]
        self.e_f = path.line_direction
        fx, fy = self.e_f
        # advancing side: where the tool surface moves with the traverse; for a ccw tool
        # (omega along +z) that is the right of the feed direction
        self.e_adv = (fy, -fx) if params.rotation_direction == 'ccw' else (-fy, fx)
        self.t_weld_s = path.dwell_s
        self.t_plunge_s = path.dwell_s - params.dwell_s - params.plunge_s
        self.t_stop_s = path.duration_s - path.dwell_s
        self.depth_full_m = params.pin_length_m + params.plunge_depth_m
        self.tau_heat_s = (0.5 * params.shoulder_diameter_m) ** 2 / self.material.diffusivity_m2_s
        tilt = math.radians(params.tilt_deg)
        self.sin_tilt, self.cos_tilt = math.sin(tilt), math.cos(tilt)
        self.pin_area_m2 = math.pi * params.pin_diameter_m ** 2 / 4.0
        self.ring_area_m2 = math.pi * (params.shoulder_diameter_m ** 2
                                       - params.pin_diameter_m ** 2) / 4.0
        self.theta_rest = ROOM_TEMPERATURE_C / self.material.solidus_c
        # the weld's temperature at the seam's traverse speed
        self.theta_weld = steady_temperature_ratio(params, path.speed_m_s)

    # -- phases ------------------------------------------------------------------------
    def depth_m(self, t_s: float) -> float:
        """Pin tip below the surface: plunge ramp, held, retract ramp (quintic)."""
        plunge = smoothstep((t_s - self.t_plunge_s) / self.params.plunge_s)
        retract = smoothstep((t_s - self.t_stop_s) / self.params.retract_s)
        return self.depth_full_m * (plunge - retract)

    def phase(self, t_s: float) -> str:
        """'before', 'plunge', 'dwell', 'weld', 'retract' or 'after' at ``t_s``."""
        if t_s < self.t_plunge_s:
            return 'before'
        if t_s < self.t_plunge_s + self.params.plunge_s:
            return 'plunge'
        if t_s < self.t_weld_s:
            return 'dwell'
        if t_s < self.t_stop_s:
            return 'weld'
        if t_s < self.t_stop_s + self.params.retract_s:
            return 'retract'
        return 'after'

    def phase_times(self) -> dict:
        """{phase: [t0_s, t1_s]} of the four phases (docs/interfaces.md, FSW windows)."""
        p = self.params
        return {'plunge': [self.t_plunge_s, self.t_plunge_s + p.plunge_s],
                'dwell': [self.t_plunge_s + p.plunge_s, self.t_weld_s],
                'weld': [self.t_weld_s, self.t_stop_s],
                'retract': [self.t_stop_s, self.t_stop_s + p.retract_s]}

    # -- temperature and areas ----------------------------------------------------------
    def temperature_ratio(self, t_s: float) -> float:
        """T / T_s: from room temperature at the plunge's start toward the weld's (lag tau)."""
        elapsed = max(0.0, t_s - self.t_plunge_s)
        return self.theta_weld + (self.theta_rest - self.theta_weld) * math.exp(
            -elapsed / self.tau_heat_s)

    def contact_area_m2(self, depth_m: float) -> float:
        """Pin end (over its chamfer) plus the shoulder ring (over the plunge depth)."""
        p = self.params
        pin = min(max(depth_m / p.pin_chamfer_m, 0.0), 1.0)
        ring = min(max((depth_m - p.pin_length_m) / p.plunge_depth_m, 0.0), 1.0)
        return self.pin_area_m2 * pin + self.ring_area_m2 * ring

    # -- forces --------------------------------------------------------------------------
    def components(self, t_s: float, speed_m_s: float) -> tuple:
        """(F_axial along the tool axis, F_traverse, F_side) in N at ``t_s`` and tool speed."""
        p = self.params
        depth = self.depth_m(t_s)
        if depth <= 0.0:
            return 0.0, 0.0, 0.0
        sigma = flow_stress_pa(self.material, self.temperature_ratio(t_s))
        axial = p.axial_pressure_factor * sigma * self.contact_area_m2(depth)
        immersed = min(depth, p.pin_length_m)
        traverse = (p.traverse_pressure_factor * sigma * p.pin_diameter_m * immersed
                    * math.tanh(max(speed_m_s, 0.0) / p.onset_speed_m_s))
        return axial, traverse, p.side_force_ratio * traverse

    def wrench(self, t_s: float, x_m: float, y_m: float, vx_m_s: float, vy_m_s: float) -> tuple:
        """
        (F_x, F_y, F_z) in N of the robot on the workpiece, base_link axes.

        F_x, F_y: the in-plane force the planar robot carries (traverse and the tilt's
        share of the axial force along the seam, side force toward the advancing side);
        F_z: the vertical component of the axial force, negative (pushing down).
        """
        speed = vx_m_s * self.e_f[0] + vy_m_s * self.e_f[1]
        axial, traverse, side = self.components(t_s, speed)
        along = traverse + axial * self.sin_tilt
        return (along * self.e_f[0] + side * self.e_adv[0],
                along * self.e_f[1] + side * self.e_adv[1],
                -axial * self.cos_tilt)


def check_timeline(params: FswParams, path) -> None:
    """Raise ValueError unless plunge + dwell and retract fit in the path's dwells."""
    needed = params.plunge_s + params.dwell_s
    if needed > path.dwell_s + 1e-12:
        raise ValueError(f'fsw.plunge_s + fsw.dwell_s ({needed:g} s) must fit in path.dwell_s '
                         f'({path.dwell_s:g} s): the tool must be in before the traverse')
    if params.retract_s > path.dwell_s + 1e-12:
        raise ValueError(f'fsw.retract_s ({params.retract_s:g} s) must fit in path.dwell_s '
                         f'({path.dwell_s:g} s): the path must stand while the tool retracts')


JOINT_NAMES = ('joint1', 'joint2')


def holding_torques(fsw: FswModel, robot, n_points: int = 201) -> dict:
    """
    Return the static joint torques J^T F along the seam and each motor's limit.

    The force along the nominal path at its nominal speed (quasi-static: the
    seam's speeds are mm/s, the inertial torques are orders of magnitude
    smaller), at ``n_points`` times over plunge to retract. The limit of joint i
    is the rotor torque at the full servo command, K_e,i * command_limit_v * N_i.
    Returns {'needed_nm': [..], 'limit_nm': [..], 'margin': [..], 'at_s': [..]}.
    """
    model = RobotModel(robot)
    path = fsw.path
    t0 = fsw.t_plunge_s
    t1 = fsw.t_stop_s + fsw.params.retract_s
    worst = [0.0, 0.0]
    at = [t0, t0]
    for i in range(n_points):
        t = t0 + (t1 - t0) * i / (n_points - 1)
        (x, y), (vx, vy) = path.tool_reference(t)
        fx, fy, _ = fsw.wrench(t, x, y, vx, vy)
        q = inverse_kinematics(model, x, y, path.elbow)
        tau = jacobian_transpose_times(model, q, (fx, fy))
        for axis in (0, 1):
            if abs(tau[axis]) > worst[axis]:
                worst[axis], at[axis] = abs(tau[axis]), t
    limit = [ke * fsw.params.command_limit_v * n for ke, n in
             zip(robot.torque_constants_nm_per_v, robot.gear_ratios)]
    margin = [lim / need if need > 0.0 else math.inf for lim, need in zip(limit, worst)]
    return {'needed_nm': worst, 'limit_nm': limit, 'margin': margin, 'at_s': at}


def check_holdable(fsw: FswModel, robot) -> dict:
    """Return :func:`holding_torques`; ValueError (one line naming the limit) if it exceeds it."""
    held = holding_torques(fsw, robot)
    for axis, name in enumerate(JOINT_NAMES):
        need, limit = held['needed_nm'][axis], held['limit_nm'][axis]
        if need > limit:
            ke = robot.torque_constants_nm_per_v[axis]
            n = robot.gear_ratios[axis]
            raise ValueError(
                f'fsw: the seam needs {need:.1f} N m at {name} (t = {held["at_s"][axis]:.2f} s), '
                f'above its motor limit {limit:.1f} N m (K_e {ke:g} N m/V x '
                f'fsw.command_limit_v {fsw.params.command_limit_v:g} V x N {n:g}): '
                'the robot cannot hold this weld')
    return held
