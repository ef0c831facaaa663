"""The visualizer's geometry (core/scene.py) against the kinematics and the force model."""

import math

import pytest

from flexjoint_ros.core import scene
from flexjoint_ros.core.milling import MillingModel, MillingParams, Workpiece
from flexjoint_ros.core.robot import forward_kinematics, RobotModel, RobotParams
from flexjoint_ros.core.trajectory import LinePath

MODEL = RobotModel(RobotParams())


@pytest.mark.parametrize('q', [(0.0, 0.0), (0.3, 1.2), (-1.0, -2.5), (2.0, 0.7)])
def test_the_arm_ends_where_eq_1_puts_the_tool_and_the_elbow_at_link_1s_length(q):
    base, elbow, tool = scene.arm_points(MODEL, q)
    assert base == (0.0, 0.0)
    assert math.hypot(*elbow) == pytest.approx(MODEL.l1, rel=1e-12)
    assert math.atan2(elbow[1], elbow[0]) == pytest.approx(math.atan2(math.sin(q[0]),
                                                                      math.cos(q[0])))
    assert tool == pytest.approx(forward_kinematics(MODEL, *q), abs=1e-15)
    link2 = math.hypot(tool[0] - elbow[0], tool[1] - elbow[1])
    assert link2 == pytest.approx(MODEL.l2, rel=1e-12)


def test_the_stock_outline_is_where_the_milling_model_finds_material():
    wp = Workpiece()
    model = MillingModel(MillingParams(), wp)
    corners = scene.stock_outline(wp)
    along = [model.path_coordinates(*c) for c in corners]
    # in the tool line's coordinates: (along the line, toward the material)
    assert [a[0] for a in along] == pytest.approx(
        [wp.stock_start_m, wp.stock_end_m, wp.stock_end_m, wp.stock_start_m], abs=1e-12)
    depth = [wp.edge_offset_m, wp.edge_offset_m, wp.edge_offset_m + wp.stock_depth_m,
             wp.edge_offset_m + wp.stock_depth_m]
    assert [a[1] for a in along] == pytest.approx(depth, abs=1e-12)


def test_a_welds_sheets_lie_either_side_of_the_seam_and_cover_it():
    path = LinePath(line_origin_m=(0.4, -0.1), line_direction=(0.6, 0.8), length_m=0.05,
                    speed_m_s=0.008, ramp_s=0.5)
    left, right = scene.sheet_outlines(path)
    a, b = scene.path_line(path)
    assert b == pytest.approx((0.4 + 0.05 * 0.6, -0.1 + 0.05 * 0.8))
    normal = (-0.8, 0.6)
    for sheet, side in ((left, 1.0), (right, -1.0)):
        offsets = [((x - a[0]) * normal[0] + (y - a[1]) * normal[1]) * side for x, y in sheet]
        assert min(offsets) == pytest.approx(0.0, abs=1e-15)
        assert max(offsets) == pytest.approx(scene.SHEET_MARGIN_M)
    assert scene.workpiece_outlines('none', Workpiece(), path) == ()


def test_a_force_arrow_is_the_force_times_the_scale_from_the_tool():
    tail, head = scene.force_arrow((0.5, 0.1), (10.0, -60.0), 1e-3)
    assert tail == (0.5, 0.1)
    assert head == pytest.approx((0.51, 0.04))


def test_frames_are_whole_in_any_order_and_an_incomplete_one_is_counted_not_sent():
    frames = scene.FrameBuffer(frame_period_ns=200, trace_points=3)
    assert frames.add(100, 'q', (0, 0)) is None          # not a frame stamp
    for part in ('force', 'q_estimated', 'q'):
        assert frames.add(200, part, part) is None
    frames.add(400, 'q', 1)                                # 400 never completes
    stamp, parts = frames.add(200, 'force_estimated', 'fe')
    assert stamp == 200 and set(parts) == set(scene.FRAME_PARTS)
    assert not frames.wants(200)                            # handed out once
    for part in scene.FRAME_PARTS:
        result = frames.add(600, part, part)
    assert result[0] == 600 and frames.incomplete == 1 and not frames.pending
    for k in range(5):
        trace = frames.add_to_trace((k, k))
    assert trace == [(2, 2), (3, 3), (4, 4)]
    with pytest.raises(ValueError, match='part must be one of'):
        frames.add(800, 'torque', 0)


def test_the_frame_period_is_a_whole_number_of_control_periods():
    assert scene.frame_period_ns(scene.SceneParams(rate_hz=50.0), 100_000) == 20_000_000
    assert scene.frame_period_ns(scene.SceneParams(rate_hz=30.0), 100_000) == 33_300_000
    assert scene.frame_period_ns(scene.SceneParams(rate_hz=1e4), 1_000_000) == 1_000_000
    for bad in ({'rate_hz': 0.0}, {'force_scale_m_per_n': -1.0}, {'trace_points': 1},
                {'trace_points': 2.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            scene.SceneParams.from_dict(bad)
