"""A shortened FSW seam through the node graph: its bag equals the core loop's, axial force too."""

from pathlib import Path

import numpy as np
import pytest
from run_helpers import leased_domain_id, record
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.core.fsw import FswModel
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.replay import replay, write_replay_bag
from flexjoint_ros.tools.report import write_report

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]


def short_seam(tmp_path) -> Path:
    """config/scenario_fsw.yaml in 0.065 s: every phase within 651 steps."""
    doc = yaml.safe_load((REPO / 'config' / 'scenario_fsw.yaml').read_text())
    shared = doc['/**']['ros__parameters']
    shared['path'].update(dwell_s=0.01, ramp_s=0.02, length_m=0.0002)
    shared['fsw'].update(plunge_s=0.006, dwell_s=0.004, retract_s=0.005)
    path = tmp_path / 'scenario_fsw_short.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_fsw_graph_equals_core_loop_with_its_axial_force(tmp_path):
    # The seam compressed into 65 ms is no weld a robot could follow: its tool lags the
    # path by about 1.1 mm, which the verdicts call diverged (exit 1, issue 19). What is
    # tested here is the graph against the core loop, so only that verdict may end it.
    bag, result = record(tmp_path / 'bag', 0.0, str(short_seam(tmp_path)),
                         '--domain-id', str(leased_domain_id()), check=False)
    assert result.returncode == 0 or (
        result.returncode == 1 and 'diverged (tool along' in result.stderr), \
        result.stderr[-3000:]
    scenario = scenario_of(bag)
    assert scenario.process_model == 'fsw'
    history = history_of(bag)
    core = simulate(scenario)
    assert len(history) == len(core) == 651
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force', 'axial_force'):
        ours, theirs = getattr(history, field), getattr(core, field)
        assert np.array_equal(ours, theirs), (
            f'{field}: max difference {np.abs(ours - theirs).max()}')
    counts = reader.topic_counts(bag)
    assert counts['/' + topics.PROCESS_AXIAL_WRENCH] == 651
    # every phase ran, with an axial force and an in-plane force in the weld
    phases = FswModel(scenario.fsw, scenario.path).phase_times()
    weld = (history.t_s > phases['weld'][0]) & (history.t_s < phases['weld'][1])
    assert history.axial_force.min() < -100.0
    assert np.linalg.norm(history.force[weld], axis=1).max() > 10.0
    assert history.axial_force[-1] == 0.0
    # the report draws the weld: its phases, the measured axial force, the weld force
    report = write_report(bag)
    assert any(p.endswith('fsw_phases.png') for p in report['figures'])
    # the visualizer draws the weld's two sheets either side of the seam, not the stock
    from flexjoint_ros.core import scene
    from flexjoint_ros.tools.marker_figure import recorded_frames
    frames = recorded_frames(bag)
    assert frames and any(p.endswith('markers.png') for p in report['figures'])
    drawn = {(round(p.x, 12), round(p.y, 12)) for p in frames[-1][1]['workpiece'].points}
    sheets = {(round(x, 12), round(y, 12)) for sheet in scene.sheet_outlines(scenario.path)
              for x, y in sheet}
    assert drawn == sheets
    assert list(report['table']['windows']) == ['plunge', 'dwell', 'weld', 'retract']
    summary = Path(report['summary']).read_text()
    assert 'Weld force (mean over the weld window)' in summary
    # replay --out copies the axial force with the rest of the truth
    replayed = tmp_path / 'replayed'
    counts = write_replay_bag(bag, replayed, replay(bag))
    assert counts['/' + topics.PROCESS_AXIAL_WRENCH] == 651
    assert np.array_equal(history_of(replayed).axial_force, history.axial_force)
