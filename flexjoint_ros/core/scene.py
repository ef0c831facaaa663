"""
The picture of a run, as plain geometry in base_link: what the visualizer draws.

No ROS here: nodes/visualizer.py turns these points into visualization_msgs markers,
and tools/plots.py draws the same workpiece outline in the report, so the two pictures
cannot disagree. Every point is (x, y) in metres in base_link (z = 0, the work plane).

- the arm: base, elbow and tool centre point of link angles q (eq. 1, link by link);
- the workpiece: the milling stock (a rectangle along the tool line, core/milling.py's
  Workpiece), or the two sheets of a weld either side of its seam (the path line);
- the commanded path: the tool line from its origin over its length;
- a force arrow: from the tool centre point along F, ``scale_m_per_n`` metres per newton.
"""

from dataclasses import dataclass
import math

from . import validation as check
from .robot import RobotModel, tool_position_terms

# A weld's scenario gives the seam but no sheet size: the sheets are drawn this far past
# each end of the seam and to each side of it (the report says so in its legend).
SHEET_MARGIN_M = 0.02


@dataclass(frozen=True)
class SceneParams(check.ParameterGroup):
    """The visualizer's parameters (group ``visualizer``): rate, arrow scale, trace length."""

    rate_hz: float = check.param(
        50.0, 'markers per second of sim time (a frame every 1 / rate_hz of the stamps)',
        'Hz', above=0.0, maximum=10_000.0)
    force_scale_m_per_n: float = check.param(
        1e-3, 'length of a force arrow per newton of force (1 mm/N: 60 N is 6 cm)', 'm/N',
        above=0.0, maximum=1.0)
    trace_points: int = check.param(
        2000, 'points kept in the tool trace (at rate_hz: 40 s of sim time at 50 Hz)',
        'points', minimum=2, maximum=100_000)

    def validate(self) -> 'SceneParams':
        check.scalar('rate_hz', self.rate_hz, positive=True, maximum=10_000.0)
        check.scalar('force_scale_m_per_n', self.force_scale_m_per_n, positive=True,
                     maximum=1.0)
        if (isinstance(self.trace_points, bool) or not isinstance(self.trace_points, int)
                or not 2 <= self.trace_points <= 100_000):
            raise ValueError(f'trace_points must be an integer in [2, 100000], '
                             f'got {self.trace_points!r}')
        return self



def frame_period_ns(params: SceneParams, dt_ns: int) -> int:
    """Return the stamp spacing of frames: 1 / rate_hz, a whole number of control periods."""
    steps = max(1, int(round(1e9 / params.rate_hz / dt_ns)))
    return steps * dt_ns


def arm_points(model: RobotModel, q: tuple) -> tuple:
    """Return (base, elbow, tool centre point) of link angles ``q``, each (x, y) in m (eq. 1)."""
    q1, q2 = q
    s1, c1 = math.sin(q1), math.cos(q1)
    elbow = (model.l1 * c1, model.l1 * s1)
    tool = tool_position_terms(model, s1, c1, math.sin(q1 + q2), math.cos(q1 + q2))
    return (0.0, 0.0), elbow, tool


def _line_frame(origin, direction) -> tuple:
    """Return the origin, unit feed direction and its left normal of a tool line."""
    fx, fy = direction
    return tuple(origin), (fx, fy), (-fy, fx)


def _at(origin, along, across, s_m: float, n_m: float) -> tuple:
    return (origin[0] + s_m * along[0] + n_m * across[0],
            origin[1] + s_m * along[1] + n_m * across[1])


def stock_outline(workpiece) -> tuple:
    """Return the milling stock's four corners (x, y) in m, in order (core/milling.Workpiece)."""
    o, ef, _ = _line_frame(workpiece.line_origin_m, workpiece.line_direction)
    en = workpiece.side_normal()
    near, far = workpiece.edge_offset_m, workpiece.edge_offset_m + workpiece.stock_depth_m
    return tuple(_at(o, ef, en, s, n) for s, n in (
        (workpiece.stock_start_m, near), (workpiece.stock_end_m, near),
        (workpiece.stock_end_m, far), (workpiece.stock_start_m, far)))


def sheet_outlines(path) -> tuple:
    """Return the weld's two sheets, left then right of the seam, four corners (x, y) each."""
    o, ef, en = _line_frame(path.line_origin_m, path.line_direction)
    m, length = SHEET_MARGIN_M, path.length_m
    return tuple(tuple(_at(o, ef, en, s, side * n) for s, n in (
        (-m, 0.0), (length + m, 0.0), (length + m, m), (-m, m))) for side in (1.0, -1.0))


def workpiece_outlines(process_model: str, workpiece, path) -> tuple:
    """Return the outlines to draw: the stock (milling), the two sheets (fsw), none else."""
    if process_model == 'milling':
        return (stock_outline(workpiece),)
    if process_model == 'fsw':
        return sheet_outlines(path)
    return ()


def path_line(path) -> tuple:
    """Return the commanded tool line's two ends (x, y) in m."""
    o, ef, en = _line_frame(path.line_origin_m, path.line_direction)
    return o, _at(o, ef, en, path.length_m, 0.0)


def force_arrow(tool_xy: tuple, force_n: tuple, scale_m_per_n: float) -> tuple:
    """Return the (tail, head) of the arrow of ``force_n`` at the tool, ``scale`` m per N."""
    x, y = tool_xy
    return (x, y), (x + scale_m_per_n * force_n[0], y + scale_m_per_n * force_n[1])


# What a frame needs, one value each, all stamped with the frame's stamp.
FRAME_PARTS = ('q', 'q_estimated', 'force', 'force_estimated')


class FrameBuffer:
    """
    Collect the four parts of each frame stamp; hand out a frame once it is whole.

    The visualizer reads the graph's per-step topics off the critical path (best effort),
    so a part may come late or never: a frame is complete when its four parts
    (FRAME_PARTS) have arrived, in any order, and a newer complete frame discards the
    older incomplete ones (counted in ``incomplete``), so that memory stays bounded and
    frames go out in stamp order. Only stamps on the frame grid (multiples of
    ``frame_period_ns``) are kept.
    """

    def __init__(self, frame_period_ns: int, trace_points: int):
        if frame_period_ns <= 0:
            raise ValueError(f'frame_period_ns must be > 0, got {frame_period_ns}')
        self.frame_period_ns = int(frame_period_ns)
        self.trace_points = int(trace_points)
        self.pending = {}      # stamp_ns -> {part: value}
        self.last_stamp_ns = -1
        self.incomplete = 0
        self.trace = []        # true tool points (x, y) of the frames handed out

    def wants(self, stamp_ns: int) -> bool:
        """Return True if ``stamp_ns`` is a frame stamp not yet handed out."""
        return stamp_ns % self.frame_period_ns == 0 and stamp_ns > self.last_stamp_ns

    def add(self, stamp_ns: int, part: str, value):
        """Add one part; return ``(stamp_ns, {part: value})`` if its frame is now whole."""
        if part not in FRAME_PARTS:
            raise ValueError(f'part must be one of {FRAME_PARTS}, got {part!r}')
        if not self.wants(stamp_ns):
            return None
        parts = self.pending.setdefault(stamp_ns, {})
        parts[part] = value
        if len(parts) < len(FRAME_PARTS):
            return None
        older = [s for s in self.pending if s < stamp_ns]
        self.incomplete += len(older)
        for s in older:
            del self.pending[s]
        del self.pending[stamp_ns]
        self.last_stamp_ns = stamp_ns
        return stamp_ns, parts

    def add_to_trace(self, tool_xy: tuple) -> list:
        """Append a tool point to the trace (the last ``trace_points`` kept); return it."""
        self.trace.append(tuple(tool_xy))
        if len(self.trace) > self.trace_points:
            del self.trace[:len(self.trace) - self.trace_points]
        return self.trace
