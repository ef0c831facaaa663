"""
Contour-milling force: the Tlusty-MacNeil model averaged over a revolution (eqs. 5-11).

Per tooth at angle phi (measured from the normal e_n toward the feed direction
e_f, in the sense the tooth turns), the chip thickness is h = f_z sin(phi) (7),
the tangential force F_t = K_t a_p h (5) and the radial force F_r = K_r F_t (6).
Averaging over a revolution of Z teeth, as eq. 9 does with its factor 2/pi for
Z = 4, gives the force of the robot on the workpiece

    F_f = Z/(2 pi) K_t a_p f_z (P + K_r Q)    along e_f,
    F_n = Z/(2 pi) K_t a_p f_z (K_r P - Q)    along e_n,

with P = sum of integrals of sin(phi) cos(phi) and Q of sin(phi)^2 over the
engaged arcs (eq. 9 integrated in closed form).

The paper gives the engaged arc only for its phase 1 (eqs. 10-11) and our copy
cuts phases 2 and 3. Here the engaged arcs are computed from the actual tool
centre against the stock (a rectangle in path coordinates): the part of the
tool circle inside the stock and in front of the tool (0 <= phi <= pi, where h
> 0). Entry, full cut and exit then all follow from one geometry, continuously
(docs/paper_corrections.md).
"""

from dataclasses import dataclass
import math

from . import validation as check

SPINDLE_DIRECTIONS = ('ccw', 'cw')
MATERIAL_SIDES = ('left', 'right')


@dataclass(frozen=True)
class MillingParams(check.ParameterGroup):
    """Table 2 machining conditions; each field is a ROS parameter of process_force."""

    tool_radius_m: float = check.param(0.010, 'R_t: tool radius (Table 2: 20 mm diameter)', 'm',
                                       above=0.0)
    depth_of_cut_m: float = check.param(0.002, 'a_p: depth of cut (Table 2)', 'm', minimum=0.0)
    specific_cutting_force_n_per_m2: float = check.param(
        1.9e9, 'K_t: specific cutting force (Table 2)', 'N/m^2', minimum=0.0)
    # Not in the paper; K_r = 0.3 is Tlusty & MacNeil's value (the paper's ref. [18]).
    radial_force_ratio: float = check.param(
        0.3, 'K_r: radial to tangential force (eq. 6; Tlusty & MacNeil)', minimum=0.0)
    spindle_speed_rpm: float = check.param(18000.0, 'N_r: spindle speed (Table 2)', 'rpm',
                                           above=0.0)
    teeth: int = check.param(4, 'number of teeth (Table 2)', minimum=1)
    # Counter-clockwise seen from +z; with the stock on the right of a +y feed
    # this is up milling.
    spindle_direction: str = check.param('ccw', 'ccw | cw seen from +z')

    def validate(self) -> 'MillingParams':
        check.scalar('tool_radius_m', self.tool_radius_m, positive=True)
        check.scalar('depth_of_cut_m', self.depth_of_cut_m, nonnegative=True)
        check.scalar('specific_cutting_force_n_per_m2', self.specific_cutting_force_n_per_m2,
                     nonnegative=True)
        check.scalar('radial_force_ratio', self.radial_force_ratio, nonnegative=True)
        check.scalar('spindle_speed_rpm', self.spindle_speed_rpm, positive=True)
        if isinstance(self.teeth, bool) or int(self.teeth) != self.teeth or self.teeth < 1:
            raise ValueError(f'teeth must be a positive integer, got {self.teeth!r}')
        check.choice('spindle_direction', self.spindle_direction, SPINDLE_DIRECTIONS)
        return self


@dataclass(frozen=True)
class Workpiece(check.ParameterGroup):
    """
    Stock as a rectangle in the coordinates of the tool line.

    ``line_origin_m`` and ``line_direction`` define the nominal tool line
    (unit feed direction e_f). The stock spans ``stock_start_m`` to
    ``stock_end_m`` along the line and lies on ``material_side`` of it, from
    ``edge_offset_m`` (distance from the tool line to the stock edge, R - a_e for
    cut width a_e) to ``edge_offset_m + stock_depth_m``.
    """

    line_origin_m: tuple = check.param((0.45, -0.26), 'start of the tool line in base_link',
                                       'm')
    line_direction: tuple = check.param((0.0, 1.0), 'unit feed direction of the tool line in '
                                        'base_link')
    stock_start_m: float = check.param(0.03, 'stock start, distance along the tool line', 'm')
    stock_end_m: float = check.param(0.49, 'stock end, distance along the tool line, beyond '
                                     'stock_start_m', 'm')
    edge_offset_m: float = check.param(0.005, 'tool line to stock edge (R - a_e)', 'm')
    stock_depth_m: float = check.param(0.05, 'extent of the stock beyond its edge', 'm',
                                       above=0.0)
    material_side: str = check.param('right', 'left | right of the feed direction')

    def validate(self) -> 'Workpiece':
        check.pair('line_origin_m', self.line_origin_m)
        d = check.pair('line_direction', self.line_direction)
        if abs(math.hypot(*d) - 1.0) > 1e-9:
            raise ValueError(f'line_direction must be a unit vector, got {self.line_direction!r}')
        start = check.scalar('stock_start_m', self.stock_start_m)
        end = check.scalar('stock_end_m', self.stock_end_m)
        if end <= start:
            raise ValueError(f'stock_end_m must exceed stock_start_m ({end} <= {start})')
        check.scalar('edge_offset_m', self.edge_offset_m)
        check.scalar('stock_depth_m', self.stock_depth_m, positive=True)
        check.choice('material_side', self.material_side, MATERIAL_SIDES)
        return self

    def side_normal(self) -> tuple:
        """Return the unit vector from the tool line toward the material."""
        fx, fy = self.line_direction
        # right of the feed direction is the feed rotated by -90 degrees
        return (fy, -fx) if self.material_side == 'right' else (-fy, fx)


class MillingModel:
    """Precomputed frame and constants of :class:`MillingParams` on a :class:`Workpiece`."""

    def __init__(self, params: MillingParams, workpiece: Workpiece):
        self.params = params.validate()
        self.workpiece = workpiece.validate()
        self.e_f = workpiece.line_direction
        fx, fy = self.e_f
        # e_n: where phi = 0 points, so that the tooth turns from e_n toward e_f.
        self.e_n = (fy, -fx) if params.spindle_direction == 'ccw' else (-fy, fx)
        e_side = workpiece.side_normal()
        self.sigma = 1.0 if (self.e_n[0] * e_side[0] + self.e_n[1] * e_side[1]) > 0 else -1.0
        self.e_side = e_side
        self.n_lo = workpiece.edge_offset_m
        self.n_hi = workpiece.edge_offset_m + workpiece.stock_depth_m
        self.s_lo = workpiece.stock_start_m
        self.s_hi = workpiece.stock_end_m
        self.tooth_pass_hz = params.teeth * params.spindle_speed_rpm / 60.0
        # Z/(2 pi) K_t a_p: force per unit feed per tooth, N/m
        self.force_per_feed = (params.teeth / (2.0 * math.pi)
                               * params.specific_cutting_force_n_per_m2 * params.depth_of_cut_m)

    def path_coordinates(self, x_m: float, y_m: float) -> tuple:
        """(s, n): distance along the tool line and toward the material, m."""
        dx = x_m - self.workpiece.line_origin_m[0]
        dy = y_m - self.workpiece.line_origin_m[1]
        return (dx * self.e_f[0] + dy * self.e_f[1],
                dx * self.e_side[0] + dy * self.e_side[1])

    def engaged_arcs(self, x_m: float, y_m: float) -> list:
        """Engaged tooth-angle intervals [(phi_s, phi_e), ...] in rad within [0, pi]."""
        radius = self.params.tool_radius_m
        s_c, n_c = self.path_coordinates(x_m, y_m)
        # Fast reject: the front half-disc cannot reach the stock.
        if (s_c + radius < self.s_lo or s_c > self.s_hi
                or n_c + radius < self.n_lo or n_c - radius > self.n_hi):
            return []
        cuts = [0.0, math.pi]
        for s_b in (self.s_lo, self.s_hi):
            a = (s_b - s_c) / radius
            if 0.0 <= a <= 1.0:
                base = math.asin(a)
                cuts.extend((base, math.pi - base))
        for n_b in (self.n_lo, self.n_hi):
            b = self.sigma * (n_b - n_c) / radius
            if -1.0 <= b <= 1.0:
                cuts.append(math.acos(b))
        cuts.sort()
        arcs = []
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            if hi - lo <= 0.0:
                continue
            mid = 0.5 * (lo + hi)
            s = s_c + radius * math.sin(mid)
            n = n_c + self.sigma * radius * math.cos(mid)
            if self.s_lo <= s <= self.s_hi and self.n_lo <= n <= self.n_hi:
                if arcs and arcs[-1][1] == lo:
                    arcs[-1] = (arcs[-1][0], hi)
                else:
                    arcs.append((lo, hi))
        return arcs

    def force(self, x_m: float, y_m: float, vx_m_s: float, vy_m_s: float) -> tuple:
        """
        Mean process force (F_x, F_y) in N of the robot on the workpiece, base_link axes.

        The feed per tooth f_z follows from the tool-centre speed along the tool
        line, so a tool at rest or moving backwards cuts nothing.
        """
        arcs = self.engaged_arcs(x_m, y_m)
        if not arcs:
            return (0.0, 0.0)
        feed_speed = vx_m_s * self.e_f[0] + vy_m_s * self.e_f[1]
        if feed_speed <= 0.0:
            return (0.0, 0.0)
        feed_per_tooth = feed_speed / self.tooth_pass_hz
        p_int = 0.0
        q_int = 0.0
        for lo, hi in arcs:
            p_int += 0.5 * (math.sin(hi) ** 2 - math.sin(lo) ** 2)
            q_int += 0.5 * (hi - lo) - 0.25 * (math.sin(2.0 * hi) - math.sin(2.0 * lo))
        scale = self.force_per_feed * feed_per_tooth
        kr = self.params.radial_force_ratio
        f_feed = scale * (p_int + kr * q_int)
        f_normal = scale * (kr * p_int - q_int)
        return (f_feed * self.e_f[0] + f_normal * self.e_n[0],
                f_feed * self.e_f[1] + f_normal * self.e_n[1])
