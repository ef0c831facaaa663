"""
visualization_msgs markers of one frame of the scene (core/scene.py), in ``base_link``.

One MarkerArray a frame, every marker in ``base_link`` (no /tf needed) and stamped with
the frame's sim time, each namespace with one marker (id 0) replaced frame by frame:

| ns | type | what |
|---|---|---|
| ``arm`` | LINE_STRIP | base, elbow, tool at the true link angles |
| ``joints`` | SPHERE_LIST | base and elbow joints, true pose |
| ``arm_estimated`` | LINE_STRIP | the same at the observer's estimate, fainter |
| ``tool`` | SPHERE | the tool centre point (true) |
| ``trace`` | LINE_STRIP | the true tool's last positions |
| ``path`` | LINE_LIST | the commanded tool line |
| ``workpiece`` | TRIANGLE_LIST | the stock (milling) or the two sheets (fsw) |
| ``force`` | ARROW | true process force at the tool, scale m/N |
| ``force_estimated`` | ARROW | estimated process force at the tool |
| ``label`` | TEXT_VIEW_FACING | the two forces in N and the arrow scale |

Marker fields follow visualization_msgs/Marker: an ARROW given two points has scale.x
the shaft diameter, scale.y the head diameter, scale.z the head length; a line's
scale.x is its width; a sphere list's scale is each sphere's diameter.
"""

import math

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped, Vector3Stamped
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ..core import scene

BASE_FRAME = 'base_link'
# heights above the work plane, so that the workpiece lies under the tool's path
WORKPIECE_Z_M = -0.002
ARM_Z_M = 0.01
LINK_WIDTH_M = 0.02
TRUE_ALPHA, ESTIMATE_ALPHA = 1.0, 0.35

_COLOURS = {
    'arm': (0.27, 0.51, 0.71, TRUE_ALPHA),
    'joints': (0.15, 0.15, 0.15, TRUE_ALPHA),
    'arm_estimated': (1.0, 0.55, 0.0, ESTIMATE_ALPHA),
    'tool': (0.1, 0.1, 0.1, TRUE_ALPHA),
    'trace': (0.0, 0.6, 0.3, 0.9),
    'path': (0.4, 0.4, 0.4, 0.8),
    'workpiece': (0.75, 0.75, 0.75, 0.9),
    'force': (0.85, 0.1, 0.1, TRUE_ALPHA),
    'force_estimated': (0.1, 0.3, 0.9, 0.8),
    'label': (0.1, 0.1, 0.1, TRUE_ALPHA),
}


def stamp_msg(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _point(xy, z: float = 0.0) -> Point:
    return Point(x=float(xy[0]), y=float(xy[1]), z=float(z))


def _marker(header: Header, ns: str, kind: int, points=(), z: float = 0.0,
            scale=(0.01, 0.01, 0.01)) -> Marker:
    marker = Marker(header=header, ns=ns, id=0, type=kind, action=Marker.ADD,
                    lifetime=Duration(sec=0, nanosec=0), frame_locked=False)
    marker.pose.orientation.w = 1.0
    marker.scale.x, marker.scale.y, marker.scale.z = (float(s) for s in scale)
    marker.color = ColorRGBA(**dict(zip('rgba', (float(c) for c in _COLOURS[ns]))))
    marker.points = [_point(p, z) for p in points]
    return marker


def _triangles(outline) -> list:
    """Two triangles of a convex quadrilateral (corners in order)."""
    a, b, c, d = outline
    return [a, b, c, a, c, d]


def scene_markers(stamp_ns: int, model, params: scene.SceneParams, frame: dict, trace,
                  static: dict) -> MarkerArray:
    """
    Return the MarkerArray of one frame.

    ``frame`` holds the parts of core.scene.FRAME_PARTS, ``trace`` the tool points,
    ``static`` {'outlines': [...], 'path': (a, b)} (core.scene.workpiece_outlines,
    path_line).
    """
    header = Header(stamp=stamp_msg(stamp_ns), frame_id=BASE_FRAME)
    true_arm = scene.arm_points(model, frame['q'][0])
    est_arm = scene.arm_points(model, frame['q_estimated'][0])
    tool = true_arm[2]
    scale = params.force_scale_m_per_n
    shaft = (0.004, 0.008, 0.012)
    markers = [
        _marker(header, 'arm', Marker.LINE_STRIP, true_arm, ARM_Z_M, (LINK_WIDTH_M, 0, 0)),
        _marker(header, 'joints', Marker.SPHERE_LIST, true_arm[:2], ARM_Z_M, (0.04,) * 3),
        _marker(header, 'arm_estimated', Marker.LINE_STRIP, est_arm, ARM_Z_M + 0.005,
                (LINK_WIDTH_M * 0.6, 0, 0)),
        _marker(header, 'trace', Marker.LINE_STRIP, trace, 0.0, (0.002, 0, 0)),
        _marker(header, 'path', Marker.LINE_LIST, static['path'], -0.001, (0.001, 0, 0)),
        _marker(header, 'workpiece', Marker.TRIANGLE_LIST,
                [p for outline in static['outlines'] for p in _triangles(outline)],
                WORKPIECE_Z_M, (1.0, 1.0, 1.0)),
        _marker(header, 'force', Marker.ARROW,
                scene.force_arrow(tool, frame['force'], scale), ARM_Z_M, shaft),
        _marker(header, 'force_estimated', Marker.ARROW,
                scene.force_arrow(tool, frame['force_estimated'], scale), ARM_Z_M + 0.004,
                tuple(s * 0.7 for s in shaft)),
    ]
    tool_marker = _marker(header, 'tool', Marker.SPHERE, (), 0.0, (0.012,) * 3)
    tool_marker.pose.position = _point(tool, ARM_Z_M)
    label = _marker(header, 'label', Marker.TEXT_VIEW_FACING, (), 0.0, (0, 0, 0.02))
    label.pose.position = _point((tool[0], tool[1] + 0.05), 0.05)
    label.text = (f'F {math.hypot(*frame["force"]):.1f} N, estimated '
                  f'{math.hypot(*frame["force_estimated"]):.1f} N '
                  f'(arrows {scale * 1e3:g} mm/N)')
    markers += [tool_marker, label]
    return MarkerArray(markers=markers)


def tool_pose(stamp_ns: int, tool_xy) -> PoseStamped:
    """Return the tool centre point as a PoseStamped in base_link (tool0 axes: base_link's)."""
    pose = PoseStamped(header=Header(stamp=stamp_msg(stamp_ns), frame_id=BASE_FRAME))
    pose.pose.position = _point(tool_xy)
    pose.pose.orientation.w = 1.0
    return pose


def tool_error(stamp_ns: int, along_m: float, across_m: float) -> Vector3Stamped:
    """
    Return the tool error for plots: x along the path, y across it to the left, m.

    The axes are the path's (no TF frame has them): the frame_id is empty.
    """
    msg = Vector3Stamped(header=Header(stamp=stamp_msg(stamp_ns), frame_id=''))
    msg.vector.x, msg.vector.y = float(along_m), float(across_m)
    return msg
