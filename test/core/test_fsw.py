"""FSW force model (core/fsw.py): hand-computed values, continuity, refusals, observer."""

import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from flexjoint_ros.core import metrics
from flexjoint_ros.core.fsw import check_holdable, FswModel, FswParams, holding_torques
from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.core.trajectory import LinePath
from flexjoint_ros.param_files import load_parameter_files, load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / 'config' / 'scenario_fsw.yaml'
SEAM = load_scenario(SCENARIO)
# the shipped seam: 1 mm AA6061, 2000 rpm, 8 mm/s, shoulder 6 mm, pin 2 x 0.8 mm, tilt 1 deg
PARAMS, PATH = SEAM.fsw, SEAM.path


def hand_weld_force(rpm, v_m_s, shoulder_m, pin_m, pin_length_m, tilt_deg, a_mpa=324.0,
                    m=1.34, solidus_c=582.0, c_a=0.43, c_t=0.40, k_s=0.2, v_c=5e-4):
    """docs/fsw_model.md written out once more: (along, side, axial) in N at full depth."""
    v_ipm = v_m_s * 60.0 / 0.0254
    theta = min(0.95, 0.7 * (rpm ** 2 / (v_ipm * 1e4)) ** 0.05)     # Arbegast & Hartley
    t_star = (theta * solidus_c - 20.0) / (solidus_c - 20.0)
    sigma = a_mpa * 1e6 * (1.0 - t_star ** m)                        # Johnson & Cook
    tilt = math.radians(tilt_deg)
    axial = c_a * sigma * math.pi * shoulder_m ** 2 / 4.0           # pin end + shoulder ring
    traverse = c_t * sigma * pin_m * pin_length_m * math.tanh(v_m_s / v_c)
    return traverse + axial * math.sin(tilt), k_s * traverse, axial


def test_weld_force_matches_hand_computation():
    """Mid-seam, nominal speed, long after the plunge: the steady weld force of the model."""
    model = FswModel(PARAMS, PATH)
    t = 5.0
    (x, y), (vx, vy) = PATH.tool_reference(t)
    assert vy == pytest.approx(0.008)
    fx, fy, fz = model.wrench(t, x, y, vx, vy)
    along, side, axial = hand_weld_force(2000.0, 0.008, 0.006, 0.002, 0.0008, 1.0)
    # +y weld, ccw tool: the advancing side is +x
    assert fy == pytest.approx(along, rel=1e-9)
    assert fx == pytest.approx(side, rel=1e-9)
    assert fz == pytest.approx(-axial * math.cos(math.radians(1.0)), rel=1e-9)
    # the numbers docs/fsw_model.md states for this seam
    assert (fy, fx, -fz) == pytest.approx((68.32, 10.26, 974.5), abs=0.06)


def test_calibration_case_lands_on_the_published_order():
    """6 mm AA6061, 1000 rpm, 200 mm/min, 20/6 mm tool: about 12 kN axial, 1.2 kN traverse."""
    params = FswParams(material='aa6061', rotation_speed_rpm=1000.0,
                       shoulder_diameter_m=0.020, pin_diameter_m=0.006, pin_length_m=0.0057,
                       sheet_thickness_m=0.0062, plunge_depth_m=0.0002, tilt_deg=2.5,
                       pin_chamfer_m=0.001)
    model = FswModel(params, LinePath(dwell_s=2.0, length_m=0.1, speed_m_s=0.2 / 60.0))
    axial, traverse, _ = model.components(10.0, 0.2 / 60.0)
    assert axial == pytest.approx(12.0e3, rel=0.02)
    assert traverse == pytest.approx(1.2e3, rel=0.02)


def _force_along_path(model, t_s):
    rows = []
    for t in t_s:
        (x, y), (vx, vy) = PATH.tool_reference(float(t))
        rows.append(model.wrench(float(t), x, y, vx, vy))
    return np.array(rows)


def test_forces_are_continuous_through_every_phase_change():
    """No jump at plunge, dwell, weld, retract: within 1 us either side, and on a fine grid."""
    model = FswModel(PARAMS, PATH)
    phases = model.phase_times()
    assert [model.phase(t0 + 1e-6) for t0, _ in phases.values()] == list(phases)
    peak = np.abs(_force_along_path(model, np.linspace(0.0, PATH.duration_s, 2001))).max(axis=0)
    for name, (t0, t1) in phases.items():
        for t in (t0, t1):
            a, b = _force_along_path(model, (t - 1e-6, t + 1e-6))
            assert np.all(np.abs(b - a) <= 1e-4 * peak + 1e-9), (name, t, a, b)
    # at the control period, no sample differs from the last by more than 1 % of the peak
    t = np.arange(0.0, PATH.duration_s, 1e-4)
    steps = np.abs(np.diff(_force_along_path(model, t), axis=0)).max(axis=0)
    assert np.all(steps < 0.01 * peak), steps / peak
    # and the force is zero before the plunge starts and after the retract ends
    assert np.all(_force_along_path(model, (0.0, phases['retract'][1] + 1e-3)) == 0.0)


def test_bad_fsw_parameters_are_refused_by_name():
    for bad, name in (({'material': 'steel'}, 'material'),
                      ({'pin_diameter_m': 0.006}, 'pin_diameter_m'),
                      ({'pin_length_m': 0.001}, 'pin_length_m'),
                      ({'tilt_deg': 6.0}, 'tilt_deg'),
                      ({'plunge_depth_m': 0.0}, 'plunge_depth_m'),
                      ({'rotation_speed_rpm': -1.0}, 'rotation_speed_rpm'),
                      ({'rotation_direction': 'up'}, 'rotation_direction')):
        with pytest.raises(ValueError, match=name):
            FswParams(**bad).validate()
    with pytest.raises(ValueError, match='path.dwell_s'):
        FswModel(FswParams(plunge_s=2.0), PATH)


def _scenario_file(tmp_path, **fsw):
    doc = yaml.safe_load(SCENARIO.read_text())
    doc['/**']['ros__parameters']['fsw'].update(fsw)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_unknown_fsw_name_is_refused(tmp_path):
    with pytest.raises(ValueError, match="fsw.pin_diamter_m.*did you mean 'fsw.pin_diameter_m'"):
        load_parameter_files([_scenario_file(tmp_path, pin_diamter_m=0.002)], 'process_force')


# 6 mm AA6061 plate with a 20 / 6 mm tool: kilonewtons in the plane
PLATE = dict(shoulder_diameter_m=0.020, pin_diameter_m=0.006, pin_length_m=0.0057,
             sheet_thickness_m=0.0062, plunge_depth_m=0.0002, tilt_deg=2.5,
             rotation_speed_rpm=1000.0)


def test_the_shipped_seam_is_held_with_margin():
    held = check_holdable(FswModel(PARAMS, PATH), SEAM.robot)
    # K_e 0.1099 N m/V x 10 V x N (157, 80)
    assert held['limit_nm'] == pytest.approx([172.543, 87.92])
    assert min(held['margin']) > 5.0


def test_an_unholdable_weld_is_refused_naming_the_limit(tmp_path):
    with pytest.raises(ValueError, match=r'needs .* N m at joint1 .* above its motor limit '
                                         r'172.5 N m'):
        check_holdable(FswModel(FswParams(**PLATE), PATH), RobotParams())
    # the same from the command line: one line, exit status 2, before any loop runs
    result = subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', 'paper-table',
                             str(_scenario_file(tmp_path, **PLATE))],
                            capture_output=True, text=True, timeout=60, cwd=REPO)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'motor limit' in lines[0], lines


def test_margin_follows_the_force():
    """Twice the traverse and axial factors, twice the torque (the static J^T F is linear)."""
    base = holding_torques(FswModel(PARAMS, PATH), SEAM.robot)
    double = FswParams(**{**PARAMS.__dict__, 'axial_pressure_factor': 0.86,
                          'traverse_pressure_factor': 0.80})
    twice = holding_torques(FswModel(double, PATH), SEAM.robot)
    assert twice['needed_nm'] == pytest.approx([2 * v for v in base['needed_nm']], rel=1e-9)


def test_observer_estimates_the_in_plane_weld_force():
    """
    Quantized closed loop, first 1.5 s of the weld: thresholds from the measured figures.

    Measured (docs/results.md, whole seam): force error in the weld max 21.9 N, rms
    2.95 N, against a weld force of 65 N; this shortened run measures the same.
    """
    scenario = load_scenario(SCENARIO, overrides={'duration_s': 3.0})
    history = simulate(scenario)
    windows = metrics.weld_windows(FswModel(scenario.fsw, scenario.path).phase_times(),
                                   history.t_s)
    assert windows['weld'] == [1.5, 3.0]
    m = (history.t_s >= 1.5) & (history.t_s <= 3.0)
    err = np.linalg.norm(history.est_force[m] - history.force[m], axis=1)
    mean_force = np.linalg.norm(history.force[m].mean(axis=0))
    assert mean_force > 60.0
    assert err.max() < 30.0
    assert np.sqrt(np.mean(err ** 2)) < 4.0
    # the axial force is recorded beside it, out of the plane
    assert history.axial_force[m].min() == pytest.approx(-974.5, abs=1.0)


def test_plunge_force_matches_hand_computation():
    """Mid-plunge (t = 0.5 s): pin only, material still heating; at rest, no traverse force."""
    model = FswModel(PARAMS, PATH)
    (x, y), (vx, vy) = PATH.tool_reference(0.5)
    assert (vx, vy) == (0.0, 0.0)
    fx, fy, fz = model.wrench(0.5, x, y, vx, vy)
    # depth: (0.8 + 0.08) mm x smoothstep(0.5) = 0.44 mm: the pin, past its 0.2 mm chamfer
    assert model.depth_m(0.5) == pytest.approx(0.44e-3, rel=1e-12)
    tau = 0.003 ** 2 / 6.9e-5                                  # (D_s / 2)^2 / a = 0.130 s
    v_ipm = 0.008 * 60.0 / 0.0254
    theta_w = 0.7 * (2000.0 ** 2 / (v_ipm * 1e4)) ** 0.05
    theta = theta_w + (20.0 / 582.0 - theta_w) * math.exp(-0.5 / tau)
    t_star = (theta * 582.0 - 20.0) / 562.0
    sigma = 324e6 * (1.0 - t_star ** 1.34)
    axial = 0.43 * sigma * math.pi * 0.002 ** 2 / 4.0
    assert -fz == pytest.approx(axial * math.cos(math.radians(1.0)), rel=1e-9)
    assert fy == pytest.approx(axial * math.sin(math.radians(1.0)), rel=1e-9)
    assert fx == 0.0
