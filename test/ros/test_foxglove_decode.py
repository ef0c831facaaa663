"""
Foxglove's own reader stack decodes every message of a recorded bag, markers included.

tools/foxglove_decode/decode.mjs reads the bag with @mcap/core and @mcap/support (zstd),
parses each channel's schema with @foxglove/rosmsg and every message with
@foxglove/rosmsg2-serialization, as the Foxglove app does. `make test` installs them
(npm ci, pinned by package-lock.json); a checkout without them fails here, naming the fix.
"""

import json
from pathlib import Path
import shutil
import subprocess

from flexjoint_ros.bag import reader
from flexjoint_ros.ros import topics

DECODER = Path(__file__).resolve().parents[2] / 'tools' / 'foxglove_decode'


def test_foxglove_decodes_every_message_of_a_bag(recorded_bag):
    assert shutil.which('node'), 'Node.js is needed: the machines have Node.js 20'
    assert (DECODER / 'node_modules' / '@mcap' / 'core').is_dir(), \
        'the Foxglove decoder is not installed: run `make foxglove-decode` (make test does)'
    (bag_file,) = list(recorded_bag.glob('*.mcap'))
    result = subprocess.run(['node', 'decode.mjs', str(bag_file)], cwd=DECODER,
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads(result.stdout)
    counts = reader.topic_counts(recorded_bag)
    assert {t: c['decoded'] for t, c in report['topics'].items()} == \
        {t: n for t, n in counts.items() if n}
    markers = report['markers']
    assert markers['arrays'] == counts['/' + topics.VISUALIZATION_MARKERS] > 0
    assert markers['frames'] == ['base_link']
    assert set(markers['namespaces']) == {
        'arm', 'joints', 'arm_estimated', 'tool', 'trace', 'path', 'workpiece', 'force',
        'force_estimated', 'label'}
